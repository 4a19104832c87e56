"""The benchmark is analysed one family per result file: the group count is each comparison's.

The default tests read a small copy of the committed results (`small_results`: a few metrics of
one main file and two sweep files, seconds to analyse); the whole of results/ is analysed by the
`slow` test only (minutes on one core)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from analysis.benchmark import analyse_benchmark, ordered, read_results
from analysis.benchmark_codebook import codebook, described, metric_unit

RESULTS = Path(__file__).resolve().parents[2] / "results"


SMALL_FILES = ("driving", "driving_style_dims", "robot_arm_n_demos")
SMALL_METRICS = ("task_accuracy", "trajectory_error", "inconsistency")  # all three in the paper family


@pytest.fixture(scope="module")
def small_results(tmp_path_factory) -> Path:
    """Three committed result files cut to three metrics: the same groups and seeds, ~1/5 the work."""
    out = tmp_path_factory.mktemp("results")
    for name in SMALL_FILES:
        df = pd.read_csv(RESULTS / f"{name}.csv")
        df[df["metric"].isin(SMALL_METRICS)].to_csv(out / f"{name}.csv", index=False)
    return out


@pytest.fixture(scope="module")
def bench(small_results):
    return analyse_benchmark(small_results)


DEFAULT_METHODS = ["pecan", "pecan-paper", "ours-l", "ours-x", "segma", "jointvae-low", "jointvae-high"]
# driving.csv was rebuilt with today's default comparison, which adds PECAN without the corners
DRIVING_METHODS = ["pecan", "pecan-paper", "pecan-no-corners", *DEFAULT_METHODS[2:]]
# the other envs' reference comparisons (issue 15): the default methods, 20 runs each unless listed
ENV_FILES = ("robot_arm", "polynomial_4", "polynomial_5", "platforms", "polynomial_6")
RUNS = 20  # every comparison (platforms and polynomial-6 were completed on 22 Dec)
# each env's appendix sweeps (PECAN only, results/README.md): the settings of each
SWEEPS = {
    "driving_style_dims": ("style_dim", (1, 2, 3)),
    "driving_n_demos": ("n_demos", (16, 32, 48, 64)),
    "robot_arm_style_dims": ("style_dim", (1, 2)),
    "robot_arm_n_demos": ("n_demos", (9, 12, 15, 18)),
    "platforms_style_dims": ("style_dim", (2, 3, 4)),
    "platforms_n_demos": ("n_demos", (27, 36, 45, 54)),
    "polynomial_4_style_dims": ("style_dim", (3, 4, 5)),
    "polynomial_4_n_demos": ("n_demos", (42, 62, 82, 102)),
    "polynomial_5_style_dims": ("style_dim", (4, 5, 6)),
    "polynomial_5_n_demos": ("n_demos", (124, 184, 244, 304)),
    "polynomial_6_style_dims": ("style_dim", (5, 6, 7)),
    "polynomial_6_n_demos": ("n_demos", (328, 528, 730, 928)),
}


def _expected_groups() -> dict[str, tuple[int, list[str]]]:
    return {
        "driving": (8, DRIVING_METHODS),
        **{name: (7, DEFAULT_METHODS) for name in ENV_FILES},
        **{name: (len(values), [f"pecan ({column}={v})" for v in values])
           for name, (column, values) in SWEEPS.items()},
    }


def _check_families(bench, files: tuple[str, ...]) -> None:
    expected = {k: v for k, v in _expected_groups().items() if k in files}
    assert {r.comparison for r in bench.results} == set(expected)
    for r in bench.results:
        k, methods = expected[r.comparison]
        assert r.k == k and [d.method for d in r.descriptives] == methods, r.comparison
        n = RUNS
        assert r.anova.df_between == k - 1 and r.anova.df_within == n * k - k  # F(6, 133) etc.
        assert r.friedman.k == k and r.friedman.n == n  # n seeds shared by every group
        if not r.friedman.ok:  # task accuracy 1.0 in every run of every setting of a sweep
            assert "same value" in r.friedman.message and not r.anova.ok
        assert len(r.pairwise) == k * (k - 1) // 2
    # the ANOVA that pooled all files had 13 groups, F(12, 247): never again
    assert max(r.k for r in bench.results) <= 8


def test_each_result_file_is_its_own_family_with_its_own_groups(bench) -> None:
    _check_families(bench, SMALL_FILES)
    assert {r.metric for r in bench.results} == set(SMALL_METRICS)


@pytest.mark.slow
def test_every_committed_result_file_is_its_own_family() -> None:
    """The whole of results/ (every file, every metric): the same checks as on the small copy."""
    files = ("driving", *ENV_FILES, *SWEEPS)
    _check_families(analyse_benchmark(RESULTS), files)


def test_primary_test_is_blocked_by_seed_and_corrected_over_the_family(bench) -> None:
    import numpy as np

    from analysis.benchmark import holm_adjust

    for r in bench.results:
        assert r.friedman.name == "Friedman" and r.family == "paper"
        assert set(r.pairwise["primary_test"]) == {"Wilcoxon signed-rank, paired by seed"}
        assert (r.pairwise["seed_pairs"] == RUNS).all()
    for comparison in SMALL_FILES:  # Holm over every pair of the family's three metrics
        members = [r for r in bench.results if r.comparison == comparison]
        raw = np.concatenate([r.pairwise["wilcoxon_p"].to_numpy(float) for r in members])
        adjusted = np.concatenate([r.pairwise["primary_p_adj"].to_numpy(float) for r in members])
        np.testing.assert_allclose(adjusted, holm_adjust(raw), equal_nan=True)
        np.testing.assert_allclose([r.friedman_p_adj for r in members],
                                   holm_adjust([r.friedman.p for r in members]), equal_nan=True)
    accuracy = bench.result("driving", "driving", "task_accuracy")
    tied = accuracy.pairwise.set_index(["group1", "group2"]).loc[("pecan", "ours-l")]  # 1.0 in every run
    assert tied["note"] == "no difference: equal in all 20 seeds" and np.isnan(tied["primary_p_adj"])


def test_sweep_settings_sort_numerically(tmp_path) -> None:
    assert ordered({"pecan (n_demos=16)", "pecan (n_demos=8)", "segma"}, ("pecan", "segma")) == [
        "pecan (n_demos=8)", "pecan (n_demos=16)", "segma"]


def test_a_metric_with_values_for_one_group_only_is_left_out_with_a_note(tmp_path) -> None:
    """A style-dimension sweep has decoded metrics at the true dimension only (NaN elsewhere): no
    one-group 'comparison' is made of them, and the notes say so."""
    rows = []
    for dim in (1, 2):
        for run in range(4):
            rows.append(("toy", "pecan", run, run, dim, "disentanglement", 0.5 + 0.1 * dim + 0.01 * run))
            rows.append(("toy", "pecan", run, run, dim, "decoded_agreement", 0.9 if dim == 2 else float("nan")))
    pd.DataFrame(rows, columns=["env", "method", "run", "seed", "style_dim", "metric", "value"]).to_csv(
        tmp_path / "toy_style_dims.csv", index=False)
    result = analyse_benchmark(tmp_path)
    assert [(r.comparison, r.metric, r.k) for r in result.results] == [("toy_style_dims", "disentanglement", 2)]
    assert any("decoded_agreement" in n and "one group only" in n for n in result.notes)


def test_codebook_covers_every_column_and_metric_and_is_committed() -> None:
    book = codebook()
    data, files, notes = read_results(RESULTS)
    # codebook.csv itself is not read as a result file; the only notes are the old files' renames
    assert files and all("written before the rename" in n for n in notes)
    columns = set()
    for name in files:
        columns |= set(pd.read_csv(RESULTS / name, nrows=1).columns)
    assert columns <= set(book.loc[book["kind"] == "column", "name"])
    assert set(data["metric"]) <= set(book.loc[book["kind"] == "metric", "name"])
    assert described("decoded_spread_p90_1") and metric_unit("decoded_spread_median_0").startswith("style")
    assert not described("decoded_spread_p90_x") and not described("made_up")
    committed = pd.read_csv(RESULTS / "codebook.csv", keep_default_na=False)
    pd.testing.assert_frame_equal(committed, book.fillna(""), check_dtype=False)


def test_the_profile_column_names_what_made_the_rows_and_is_no_sweep(tmp_path) -> None:
    from analysis.benchmark import read_result_file

    rows = [("driving", "ours", m, r, r, "task_accuracy", 1.0) for m in ("pecan", "segma") for r in range(2)]
    df = pd.DataFrame(rows, columns=["env", "profile", "method", "run", "seed", "metric", "value"])
    df.to_csv(tmp_path / "driving.csv", index=False)
    data, _ = read_result_file(tmp_path / "driving.csv")
    assert sorted(set(data["method"])) == ["pecan", "segma"]
    # a file that somehow mixes profiles keeps them apart as groups
    df.loc[df.method == "segma", "profile"] = "paper"
    df.to_csv(tmp_path / "mixed.csv", index=False)
    data, _ = read_result_file(tmp_path / "mixed.csv")
    assert sorted(set(data["method"])) == ["pecan (profile=ours)", "segma (profile=paper)"]
