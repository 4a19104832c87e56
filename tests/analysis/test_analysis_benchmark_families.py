"""The benchmark is analysed one family per result file: the group count is each comparison's."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from analysis.benchmark import analyse_benchmark, ordered, read_results
from analysis.benchmark_codebook import codebook, described, metric_unit

RESULTS = Path(__file__).resolve().parents[2] / "results"


@pytest.fixture(scope="module")
def bench():
    return analyse_benchmark(RESULTS)


DEFAULT_METHODS = ["pecan", "pecan-paper", "ours-l", "ours-x", "segma", "jointvae-low", "jointvae-high"]
# the other envs' reference comparisons (issue 15): the default methods, 20 runs each unless listed
ENV_FILES = ("robot_arm", "polynomial_4", "polynomial_5", "platforms", "polynomial_6")
RUNS = {"platforms": 10, "polynomial_6": 4}  # stopped early on the loaded machine (results/README.md)


def test_each_result_file_is_its_own_family_with_its_own_groups(bench) -> None:
    expected = {
        "driving": (7, DEFAULT_METHODS),
        **{name: (7, DEFAULT_METHODS) for name in ENV_FILES},
        "driving_style_dims": (3, [f"pecan (style_dim={d})" for d in (1, 2, 3)]),
        "driving_n_demos": (4, [f"pecan (n_demos={n})" for n in (16, 32, 48, 64)]),
    }
    assert {r.comparison for r in bench.results} == set(expected)
    for r in bench.results:
        k, methods = expected[r.comparison]
        assert r.k == k and [d.method for d in r.descriptives] == methods, r.comparison
        n = RUNS.get(r.comparison, 20)
        assert r.anova.df_between == k - 1 and r.anova.df_within == n * k - k  # F(6, 133) etc.
        assert r.friedman.k == k and r.friedman.n == n  # n seeds shared by every group
        if not r.friedman.ok:  # task accuracy 1.0 in every run of every setting of a sweep
            assert "same value" in r.friedman.message and not r.anova.ok
        assert len(r.pairwise) == k * (k - 1) // 2
    # the ANOVA that pooled all files had 13 groups, F(12, 247): never again
    assert max(r.k for r in bench.results) == 7


def test_primary_test_follows_the_variance_rule(bench) -> None:
    for r in bench.results:
        flat = any(min(v) == max(v) for v in r.values.values())
        if flat:
            assert r.primary == "kruskal"
        elif r.levene.p < 0.05:
            assert r.primary == "welch" and r.welch.ok
        else:
            assert r.primary == "anova"
    traj = next(r for r in bench.results if r.comparison == "driving" and r.metric == "trajectory_error")
    assert traj.primary == "welch"  # Levene fails: F(5, 114) = 8.05
    accuracy = next(r for r in bench.results if r.comparison == "driving" and r.metric == "task_accuracy")
    assert accuracy.primary == "kruskal"  # pecan, ours-l, ours-x, segma: 1.0 in every run


def test_sweep_settings_sort_numerically(tmp_path) -> None:
    assert ordered({"pecan (n_demos=16)", "pecan (n_demos=8)", "segma"}, ("pecan", "segma")) == [
        "pecan (n_demos=8)", "pecan (n_demos=16)", "segma"]


def test_codebook_covers_every_column_and_metric_and_is_committed() -> None:
    book = codebook()
    data, files, notes = read_results(RESULTS)
    assert files and not notes  # codebook.csv itself is not read as a result file
    columns = set()
    for name in files:
        columns |= set(pd.read_csv(RESULTS / name, nrows=1).columns)
    assert columns <= set(book.loc[book["kind"] == "column", "name"])
    assert set(data["metric"]) <= set(book.loc[book["kind"] == "metric", "name"])
    assert described("decoded_spread_p90_1") and metric_unit("decoded_spread_median_0").startswith("style")
    assert not described("decoded_spread_p90_x") and not described("made_up")
    committed = pd.read_csv(RESULTS / "codebook.csv", keep_default_na=False)
    pd.testing.assert_frame_equal(committed, book.fillna(""), check_dtype=False)
