"""The claims tables: the paper's claims judged by the report's own analysis (so claims and
report agree on every verdict), the paper's test (ANOVA, Tukey HSD) beside it checked against
scipy, the paper-profile column, and clear errors on a bad claims file."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from analysis.benchmark import analyse_benchmark
from study.benchmark.claims import PAPER_ENVS, judge_all, load_claims, main, parse_claims, write_tables

# Means per (method, metric) of a made-up driving.csv; 12 runs each (seed = run), noise sd 0.05.
CENTRES = {
    "pecan": {"monotonicity": 0.80, "trajectory_error": 0.50, "inconsistency": 0.30},
    "ours-l": {"monotonicity": 0.79, "trajectory_error": 0.20, "inconsistency": 0.90},
    "ours-x": {"monotonicity": 0.50, "trajectory_error": 0.60, "inconsistency": 0.31},
    "segma": {"monotonicity": 0.30, "trajectory_error": 0.55, "inconsistency": 0.80},
}
RUNS = 12  # 12 seeds: the exact seed-paired p can reach 2 / 4096, under Holm over 18 pairs
SECTION5 = ["pecan", "ours-l", "ours-x", "segma"]


def _write(path, rows, extra=()):
    pd.DataFrame(rows, columns=["env", "method", "run", "seed", *extra, "metric", "value"]).to_csv(path, index=False)


def _results(tmp_path, stem="driving", shift=0.0):
    rng = np.random.default_rng(1)
    rows = []
    for method, metrics in CENTRES.items():
        for run in range(RUNS):
            for metric, mu in metrics.items():
                rows.append(("driving", method, run, run, metric, mu + shift + 0.05 * rng.standard_normal()))
            rows.append(("driving", method, run, run, "monotonicity_scaled", 0.5))
            rows.append(("driving", method, run, run, "task_accuracy", 1.0))
    _write(tmp_path / f"{stem}.csv", rows)
    return tmp_path


def _values(path, method, metric):
    df = pd.read_csv(path)
    return df[(df.method == method) & (df.metric == metric)].sort_values("run")["value"].to_numpy()


def _by_id(verdicts):
    return {v.claim.id: v for v in verdicts}


def test_pair_verdicts_are_the_reports_rows_and_the_papers_tukey_matches_scipy(tmp_path) -> None:
    results = _results(tmp_path)
    claims = load_claims()
    out = judge_all(results, claims)
    ours = _by_id(out["paper"]["driving"]["ours"])
    pairs = analyse_benchmark(results).pairwise_table().set_index(["metric", "group1", "group2"])
    for cid, metric, a, b in (("5-mono-oursx", "monotonicity", "pecan", "ours-x"),
                              ("5-incons-oursl", "inconsistency", "pecan", "ours-l"),
                              ("5-incons-oursx", "inconsistency", "pecan", "ours-x")):
        v = ours[cid]
        assert v.p == pairs.loc[(metric, a, b), "primary_p_adj"], cid  # the report's own row
        tukey = stats.tukey_hsd(*[_values(results / "driving.csv", m, metric) for m in SECTION5])
        expected = tukey.pvalue[SECTION5.index(a), SECTION5.index(b)]
        assert v.paper_p == pytest.approx(expected, rel=1e-3, abs=1e-6), cid
    assert ours["5-mono-oursx"].reproduced is True  # 0.50 vs 0.80 in every seed
    assert ours["5-incons-oursx"].reproduced is True  # 0.31 vs 0.30: not different
    assert ours["5-mono-oursl"].reproduced is True  # 0.79 vs 0.80
    assert ours["5-traj-oursl-lowest"].reproduced is True and "means only" in ours["5-traj-oursl-lowest"].test
    # every task accuracy is 1.0: "PECAN higher than Ours-L" fails, "not different from SeGMA" holds
    assert ours["5-task-oursl"].reproduced is False and ours["5-task-segma-driving"].reproduced is True
    for cid in ("A-task-jv", "A-mono-jvh"):  # Joint VAE not in the file
        assert ours[cid].reproduced is None and "not run: jointvae" in ours[cid].why
    assert ours["B-task-extra"].reproduced is None and ours["B-task-extra"].why == "no style_dims results file"


def test_omnibus_claims_use_friedman_on_the_papers_groups_with_the_anova_beside(tmp_path) -> None:
    results = _results(tmp_path)
    ours = _by_id(judge_all(results, load_claims())["paper"]["driving"]["ours"])
    v = ours["5-mono-effect"]
    groups = [_values(results / "driving.csv", m, "monotonicity") for m in SECTION5]
    assert v.paper_p == pytest.approx(stats.f_oneway(*groups).pvalue, rel=1e-9)
    assert v.paper_test.startswith("ANOVA F(3, 44)")
    friedman = stats.friedmanchisquare(*groups)
    # Holm over the paper family's metrics of the 4-method comparison: p_adj >= the raw p
    assert v.p >= friedman.pvalue and v.test.startswith(f"Friedman χ²(3) = {friedman.statistic:.3f}")
    assert v.reproduced is True and v.agree is True


def test_appendix_d_compares_pecan_across_the_polynomial_files(tmp_path) -> None:
    rng = np.random.default_rng(4)
    for d, mono in ((4, 0.85), (5, 0.80), (6, 0.60)):
        rows = [(f"polynomial-{d}", "pecan", run, run, "monotonicity", mono + 0.02 * rng.standard_normal())
                for run in range(RUNS)]
        rows += [(f"polynomial-{d}", "segma", run, run, "monotonicity", 0.3) for run in range(RUNS)]
        _write(tmp_path / f"polynomial_{d}.csv", rows)
    out = judge_all(tmp_path, load_claims())
    v = _by_id(out["paper"]["polynomial"]["ours"])["D-mono"]
    assert v.groups == ("pecan (d=4)", "pecan (d=5)", "pecan (d=6)")
    assert v.reproduced is False  # monotonicity falls with d here: "unaffected" does not hold
    groups = [_values(tmp_path / f"polynomial_{d}.csv", "pecan", "monotonicity") for d in (4, 5, 6)]
    assert v.paper_p == pytest.approx(stats.f_oneway(*groups).pvalue, rel=1e-9)
    # the polynomial files are beyond the paper for §5's claims: a table of their own
    assert "polynomial-4" in out["beyond"] and all(not c.startswith("D-") for c in
                                                    (x.claim.id for x in out["beyond"]["polynomial-4"]))


def test_a_paper_profile_file_adds_its_column_and_headline(tmp_path) -> None:
    _results(tmp_path)
    without = write_tables(tmp_path, tmp_path / "claims")["driving.md"]
    assert "No paper-profile results yet" in without and "| profile paper |" not in without
    (tmp_path / "paper").mkdir()
    _results(tmp_path / "paper", shift=0.0)  # where `pecan-study benchmark --profile paper` writes
    written = write_tables(tmp_path, tmp_path / "claims")
    md = written["driving.md"]
    assert "profile ours:" in md and "**Profile paper:" in md and "| profile paper |" in md
    assert "`paper/driving.csv`" in md
    assert "beyond-the-paper.md" in written and "never counted as reproductions" in written["beyond-the-paper.md"]


def test_pecan_without_corners_gets_its_own_column_with_pecan_swapped_for_it(tmp_path) -> None:
    _results(tmp_path)
    assert "ours without corners" not in judge_all(tmp_path, load_claims())["paper"]["driving"]
    df = pd.read_csv(tmp_path / "driving.csv")
    blind = df[df.method == "pecan"].assign(method="pecan-no-corners")
    blind.loc[blind.metric == "monotonicity", "value"] -= 0.55  # below segma's 0.30
    pd.concat([df, blind]).to_csv(tmp_path / "driving.csv", index=False)
    out = judge_all(tmp_path, load_claims())["paper"]["driving"]
    ours, blind_v = _by_id(out["ours"]), _by_id(out["ours without corners"])
    assert ours["5-mono-segma"].reproduced is True and blind_v["5-mono-segma"].reproduced is False
    assert blind_v["5-mono-segma"].claim.b == ("pecan-no-corners",) and "pecan-no-corners" in blind_v["5-mono-segma"].ours
    md = write_tables(tmp_path, tmp_path / "claims")["driving.md"]
    assert "**Profile ours without corners:" in md and "| profile ours without corners |" in md


def test_old_files_monotonicity_is_read_as_scaled_and_the_table_says_so(tmp_path) -> None:
    rows = [("driving", m, run, run, "monotonicity", mu["monotonicity"]) for m, mu in CENTRES.items()
            for run in range(RUNS)]  # an old sweep-like file: only the scaled monotonicity
    _write(tmp_path / "driving.csv", rows)
    md = write_tables(tmp_path, tmp_path / "claims")["driving.md"]
    assert "scaled monotonicity: the file has no paper definition" in md


def _claim(**kw):
    base = {"id": "x", "section": "§5", "quote": "q", "direction": "d", "envs": ["driving"], "file": "main",
            "metric": "monotonicity", "relation": "higher", "a": "pecan", "b": ["segma"]}
    base.update(kw)
    return {"claim": [base]}


@pytest.mark.parametrize("fields, message", [
    ({"section": "Z"}, "section 'Z'"),
    ({"file": "other"}, "file 'other'"),
    ({"relation": "bigger"}, "relation 'bigger'"),
    ({"a": "nobody"}, "'nobody' is not a method"),
    ({"a": "pecan@style_dim=true"}, "plain method names"),
    ({"envs": ["robot-arm"]}, "not environments the paper ran"),
    ({"family": "Q"}, "family 'Q'"),
    ({"colour": "red"}, "unknown field(s) ['colour']"),
])
def test_bad_claims_are_refused_clearly(fields, message) -> None:
    with pytest.raises(ValueError) as info:
        parse_claims(_claim(**fields))
    assert message in str(info.value) and "claim 'x'" in str(info.value)


def test_the_shipped_claims_carry_the_papers_words_and_statistics() -> None:
    claims = {c.id: c for c in load_claims()}
    assert len(claims) == len(set(claims)) >= 50
    assert set().union(*(c.envs for c in claims.values())) == set(PAPER_ENVS)
    assert claims["5-task-effect-driving"].paper == "F(3, 76) = 58.7, p < 0.01"
    assert claims["5-task-segma-driving"].paper == "Tukey p = 0.57"
    assert claims["5-traj-oursl-robot"].envs == ("platforms",) and claims["5-traj-oursl-robot"].relation == "higher"
    assert claims["A-traj-jv"].relation == "lower" and claims["A-traj-jv"].b == ("jointvae-low", "jointvae-high")
    assert claims["D-mono"].paper == "F(2, 57) = 2.0, p > 0.05" and claims["D-mono"].relation == "no-effect"
    assert all(c.quote and c.direction for c in claims.values())


def test_cli_writes_the_tables(tmp_path, capsys) -> None:
    _results(tmp_path)
    main(["--results", str(tmp_path), "--out-dir", str(tmp_path / "out")])
    assert (tmp_path / "out" / "driving.md").is_file() and (tmp_path / "out" / "beyond-the-paper.md").is_file()
    assert "driving.md: **" in capsys.readouterr().out


@pytest.mark.slow
def test_committed_tables_are_up_to_date(tmp_path) -> None:
    """results/claims/ is what the generator makes of the committed results (minutes on one core)."""
    from pathlib import Path

    results = Path(__file__).resolve().parents[3] / "results"
    written = write_tables(results, tmp_path)
    for name, md in written.items():
        assert (results / "claims" / name).read_text(encoding="utf-8") == md, name
    assert not math.isnan(len(written))
