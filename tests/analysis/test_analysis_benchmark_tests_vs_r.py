"""The benchmark's blocked analysis against R 4.2.2 (R calls in the comments).

Data: R's PlantGrowth (weight by group, 10 per group) with `d$seed <- rep(0:9, 3)` as the blocks,
and `d$tg <- ToothGrowth$len[1:30]` as a second metric of the same runs (it has ties: R's normal
approximation). Written as a benchmark CSV, weight as trajectory_error and tg as inconsistency, so
both are in the declared 'paper' family and Holm runs over their 6 pairs and 2 Friedman tests.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from analysis.benchmark import analyse_benchmark, holm_adjust, metric_family, normalise_metric_names
from analysis.benchmark_tests import friedman, oneway_anova, signed_rank

WEIGHT = [4.17, 5.58, 5.18, 6.11, 4.50, 4.61, 5.17, 4.53, 5.33, 5.14,
          4.81, 4.17, 4.41, 3.59, 5.87, 3.83, 6.03, 4.89, 4.32, 4.69,
          6.31, 5.12, 5.54, 5.50, 5.37, 5.29, 4.92, 6.15, 5.80, 5.26]  # fmt: skip
TG = [4.2, 11.5, 7.3, 5.8, 6.4, 10.0, 11.2, 11.2, 5.2, 7.0, 16.5, 16.5, 15.2, 17.3, 22.5,
      17.3, 13.6, 14.5, 18.8, 15.5, 23.6, 18.5, 33.9, 25.5, 26.4, 32.5, 26.7, 21.5, 23.3, 29.5]  # fmt: skip
GROUPS = ["ctrl"] * 10 + ["trt1"] * 10 + ["trt2"] * 10


def _write(directory, extra_rows=()):
    rows = [("toy", g, i % 10, i % 10, "trajectory_error", w) for i, (g, w) in enumerate(zip(GROUPS, WEIGHT))]
    rows += [("toy", g, i % 10, i % 10, "inconsistency", t) for i, (g, t) in enumerate(zip(GROUPS, TG))]
    rows += list(extra_rows)
    pd.DataFrame(rows, columns=["env", "method", "run", "seed", "metric", "value"]).to_csv(
        directory / "toy.csv", index=False)


def test_paired_wilcoxon_and_friedman_match_r() -> None:
    w = np.array(WEIGHT)
    # R: wilcox.test(w[g=="trt2"], w[g=="trt1"], paired=TRUE): V = 50, p-value = 0.01953125 (exact)
    r = signed_rank(w[20:], w[10:20])
    assert r.statistic == 50 and r.exact and r.p == pytest.approx(0.01953125, abs=1e-12)
    # R: wilcox.test(w[g=="trt1"], w[g=="ctrl"], paired=TRUE): V = 18, p-value = 0.375
    r = signed_rank(w[10:20], w[:10])
    assert r.statistic == 18 and r.p == pytest.approx(0.375, abs=1e-12)
    t = np.array(TG)
    # R: wilcox.test(tg[g=="trt2"], tg[g=="ctrl"], paired=TRUE): V = 55, p = 0.005889270042 (ties: normal)
    r = signed_rank(t[20:], t[:10])
    assert r.statistic == 55 and not r.exact and r.p == pytest.approx(0.005889270042, abs=1e-10)
    # R: friedman.test(tg ~ group | seed, d): chi-squared = 20, df = 2, p-value = 4.539992976e-05
    f = friedman(t.reshape(3, 10).T)
    assert (f.statistic, f.df1) == (pytest.approx(20.0), 2) and f.p == pytest.approx(4.539992976e-05, rel=1e-9)
    # R: summary(aov(tg ~ group, d)): F(2, 27) = 67.07238, p = 3.3573e-11
    a = oneway_anova([t[:10], t[10:20], t[20:]])
    assert (a.df_between, a.df_within) == (2, 27)
    assert a.f == pytest.approx(67.07238, abs=1e-5) and a.p == pytest.approx(3.3573e-11, rel=1e-4)


def test_holm_matches_p_adjust() -> None:
    # R: p.adjust(c(0.01, NA, 0.04, 0.03, 0.2), "holm"): 0.04 NA 0.09 0.09 0.20
    out = holm_adjust([0.01, math.nan, 0.04, 0.03, 0.2])
    assert np.isnan(out[1])
    np.testing.assert_allclose(out[[0, 2, 3, 4]], [0.04, 0.09, 0.09, 0.20], atol=1e-12)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        holm_adjust([0.5, 1.5])


def test_family_correction_runs_over_every_pair_of_every_metric_of_the_family(tmp_path) -> None:
    _write(tmp_path)
    bench = analyse_benchmark(tmp_path)
    assert {r.family for r in bench.results} == {"paper"}
    pairs = bench.pairwise_table().set_index(["metric", "group1", "group2"])
    # R: p <- c(pw(d$weight), pw(d$tg)); p.adjust(p, "holm") with pw = the seed-paired wilcox.test of
    # (trt1, ctrl), (trt2, ctrl), (trt2, trt1)
    expected = {("trajectory_error", "ctrl", "trt1"): 0.375, ("trajectory_error", "ctrl", "trt2"): 0.26171875,
                ("trajectory_error", "trt1", "trt2"): 0.05859375, ("inconsistency", "ctrl", "trt1"): 0.01171875,
                ("inconsistency", "ctrl", "trt2"): 0.02355708017, ("inconsistency", "trt1", "trt2"): 0.01171875}
    for key, p in expected.items():
        assert pairs.loc[key, "primary_p_adj"] == pytest.approx(p, abs=1e-9), key
    # R: p.adjust(c(friedman weight p, friedman tg p), "holm"): 0.1224564283 9.079985952e-05
    by_metric = {r.metric: r for r in bench.results}
    assert by_metric["trajectory_error"].friedman.p == pytest.approx(0.1224564283, rel=1e-9)
    assert by_metric["trajectory_error"].friedman_p_adj == pytest.approx(0.1224564283, rel=1e-9)
    assert by_metric["inconsistency"].friedman_p_adj == pytest.approx(9.079985952e-05, rel=1e-9)


def test_a_one_run_method_is_not_computable_where_variance_is_needed_and_the_rest_still_runs(tmp_path) -> None:
    _write(tmp_path, [("toy", "solo", 0, 0, "trajectory_error", 5.0), ("toy", "solo", 0, 0, "inconsistency", 9.0)])
    bench = analyse_benchmark(tmp_path)
    r = next(x for x in bench.results if x.metric == "trajectory_error")
    assert r.excluded == ["solo"] and r.k == 4
    assert r.friedman.ok and r.friedman.k == 3 and r.friedman.p == pytest.approx(0.1224564283, rel=1e-9)
    assert r.anova.ok and (r.anova.df_between, r.anova.df_within) == (3, 27)  # the classic ANOVA pools
    solo = r.pairwise[(r.pairwise.group1 == "solo") | (r.pairwise.group2 == "solo")]
    assert len(solo) == 3 and solo["primary_p_adj"].isna().all()
    assert (solo["note"] == "not computable: one run only: solo").all()
    rest = r.pairwise[(r.pairwise.group1 != "solo") & (r.pairwise.group2 != "solo")]
    assert rest["primary_p_adj"].notna().all()  # the same 6 hypotheses in the family as without solo
    assert rest.set_index(["group1", "group2"]).loc[("trt1", "trt2"), "primary_p_adj"] == pytest.approx(0.05859375)


def test_declared_families_keep_restated_metrics_apart() -> None:
    assert metric_family("monotonicity") == metric_family("task_accuracy") == "paper"
    assert metric_family("decoded_agreement") == "decoded"
    # a second definition or a per-dimension component is never in a family with what it restates
    for metric in ("monotonicity_scaled", "inconsistency_rel", "decoded_spread_median_0"):
        assert metric_family(metric) == metric


def test_old_files_read_monotonicity_as_the_scaled_one() -> None:
    old = pd.DataFrame({"metric": ["monotonicity", "monotonicity_raw", "task_accuracy"], "value": [0.8, 0.3, 1.0]})
    new, note = normalise_metric_names(old)
    assert list(new["metric"]) == ["monotonicity_scaled", "monotonicity", "task_accuracy"] and "before" in note
    sweep, note = normalise_metric_names(old.iloc[[0, 2]])
    assert list(sweep["metric"]) == ["monotonicity_scaled", "task_accuracy"] and "without" in note
    today = pd.DataFrame({"metric": ["monotonicity", "monotonicity_scaled"], "value": [0.3, 0.8]})
    same, note = normalise_metric_names(today)
    assert list(same["metric"]) == ["monotonicity", "monotonicity_scaled"] and note is None
