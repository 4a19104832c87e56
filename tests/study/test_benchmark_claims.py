"""The claims tables: verdicts on small made-up CSVs against p-values computed independently with
scipy (scipy.stats.tukey_hsd, scipy.stats.f_oneway), and clear errors on a bad claims file."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from study.benchmark.claims import (
    Claim,
    evaluate_claim,
    evaluate_env,
    load_claims,
    main,
    parse_claims,
    read_env,
)
from study.benchmark.summary import load_results

# Means per (method, metric) of the made-up main CSV; 6 runs each, noise sd 0.05 (seeded).
CENTRES = {
    "pecan": {"monotonicity": 0.80, "trajectory_error": 0.50},
    "ours-l": {"monotonicity": 0.79, "trajectory_error": 0.20},
    "ours-x": {"monotonicity": 0.50, "trajectory_error": 0.60},
    "segma": {"monotonicity": 0.30, "trajectory_error": 0.55},
}
RUNS = 6


def _write(path, rows, extra=()):
    pd.DataFrame(rows, columns=["env", "method", "run", "seed", *extra, "metric", "value"]).to_csv(path, index=False)
    return path


def _main_csv(tmp_path):
    rng = np.random.default_rng(1)
    rows = []
    for method, metrics in CENTRES.items():
        for run in range(RUNS):
            for metric, mu in metrics.items():
                rows.append(("driving", method, run, run, metric, mu + 0.05 * rng.standard_normal()))
            rows.append(("driving", method, run, run, "task_accuracy", 1.0))
    return _write(tmp_path / "toy.csv", rows)


def _n_demos_csv(tmp_path):
    rng = np.random.default_rng(2)
    rows = []
    for n, traj in ((16, 1.0), (32, 0.5), (48, 0.3)):
        for run in range(RUNS):
            rows.append(("driving", "pecan", run, run, n, "trajectory_error", traj + 0.05 * rng.standard_normal()))
            rows.append(("driving", "pecan", run, run, n, "monotonicity", 0.7 + 0.05 * rng.standard_normal()))
    return _write(tmp_path / "toy_n_demos.csv", rows, extra=("n_demos",))


def _values(path, method, metric):
    df = pd.read_csv(path)
    return df[(df.method == method) & (df.metric == metric)].sort_values("run")["value"].to_numpy()


def _scipy_tukey_p(path, metric, methods, a, b):
    res = stats.tukey_hsd(*[_values(path, m, metric) for m in methods])
    return float(res.pvalue[methods.index(a), methods.index(b)])


def test_verdicts_and_p_match_scipy(tmp_path) -> None:
    path = _main_csv(tmp_path)
    _n_demos_csv(tmp_path)
    claims = load_claims()
    by_id = {v.claim.id: v for v in evaluate_env(read_env(path), claims)}
    family = ["pecan", "ours-l", "ours-x", "segma"]  # the §5 family of claims.toml

    v = by_id["5-mono-oursx"]  # PECAN more monotonic than Ours-X: 0.80 vs 0.50
    assert v.reproduced is True
    assert v.p == pytest.approx(_scipy_tukey_p(path, "monotonicity", family, "pecan", "ours-x"), rel=1e-3, abs=1e-6)
    v = by_id["5-mono-oursl"]  # Ours-L ≈ PECAN: 0.79 vs 0.80, not significant
    assert v.reproduced is True and v.p >= 0.05
    assert v.p == pytest.approx(_scipy_tukey_p(path, "monotonicity", family, "ours-l", "pecan"), rel=1e-3)
    v = by_id["5-traj-oursl"]  # Ours-L lowest: p is the largest of its three pairs
    expected = max(_scipy_tukey_p(path, "trajectory_error", family, "ours-l", m) for m in ("pecan", "ours-x", "segma"))
    assert v.reproduced is True and v.p == pytest.approx(expected, rel=1e-3, abs=1e-6)
    v = by_id["5-task-oursl"]  # every task accuracy is 1.0: no variance, equal means -> not higher
    assert v.reproduced is False and v.p == 1.0 and "no variance" in v.test
    assert "pecan higher than ours-l in 0 / 6 runs (6 ties)" in v.detail
    for cid in ("A-task-jvl", "A-mono-jvh", "A-traj-jvl"):  # Joint VAE not in the CSV
        assert by_id[cid].reproduced is None and "not run: jointvae" in by_id[cid].why_not_evaluated
    for cid in ("B-task-extra", "B-mono-extra"):  # no style_dims CSV beside it
        assert by_id[cid].reproduced is None and by_id[cid].why_not_evaluated == "no style_dims CSV"

    # appendix C from the sweep file found beside the main CSV
    sweep = tmp_path / "toy_n_demos.csv"
    df = pd.read_csv(sweep)
    groups = [df[(df.n_demos == n) & (df.metric == "monotonicity")]["value"].to_numpy() for n in (16, 32, 48)]
    v = by_id["C-mono"]
    assert v.p == pytest.approx(stats.f_oneway(*groups).pvalue, rel=1e-6)
    assert v.reproduced is (v.p >= 0.05)
    assert v.test.startswith("one-way ANOVA F(2, 15)")
    v = by_id["C-traj"]  # 32 and 48 demos each below 16
    assert v.groups == ("pecan (n_demos=32)", "pecan (n_demos=48)", "pecan (n_demos=16)")
    assert v.reproduced is True
    traj = [df[(df.n_demos == n) & (df.metric == "trajectory_error")]["value"].to_numpy() for n in (16, 32, 48)]
    p_ref = stats.tukey_hsd(*traj).pvalue
    assert v.p == pytest.approx(max(p_ref[0, 1], p_ref[0, 2]), rel=1e-3, abs=1e-6)


def test_style_dim_true_resolves_to_the_envs_dimension(tmp_path) -> None:
    rng = np.random.default_rng(3)
    rows = [("driving", "pecan", run, run, dim, "monotonicity", mu + 0.02 * rng.standard_normal())
            for dim, mu in ((1, 0.4), (2, 0.8), (3, 0.5)) for run in range(RUNS)]
    rows += [("driving", "pecan", run, run, dim, "task_accuracy", 1.0) for dim in (1, 2, 3) for run in range(RUNS)]
    _write(tmp_path / "toy_style_dims.csv", rows, extra=("style_dim",))
    main_path = _main_csv(tmp_path)
    by_id = {v.claim.id: v for v in evaluate_env(read_env(main_path), load_claims())}
    assert by_id["B-mono-fewer"].groups == ("pecan (style_dim=1)", "pecan (style_dim=2)")  # driving: 2-D style
    assert by_id["B-mono-fewer"].reproduced is True
    assert by_id["B-mono-extra"].reproduced is False  # 0.5 vs 0.8: the extra dimension hurts here
    assert by_id["B-incons-extra"].why_not_evaluated == "no inconsistency rows"


def _claim(**kw):
    base = dict(id="x", section="§5", text="t", source="s", file="main", metric="monotonicity", a="pecan",
                relation="higher", b="segma")
    base.update(kw)
    return {"claim": [base]}


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        (dict(metric="monotonicty"), "claim 'x': unknown metric 'monotonicty' (valid: task_accuracy"),
        (dict(a="pecann"), "claim 'x': unknown method 'pecann' (valid: pecan"),
        (dict(b=["pecan", "bogus"], relation="lowest"), "unknown method 'bogus'"),
        (dict(relation="bigger"), "relation 'bigger' is not one of"),
        (dict(file="main", a="pecan@style_dim=3"), "names a sweep setting but the claim reads the main CSV"),
        (dict(file="n_demos", a="pecan@n_demos=most", b="pecan@n_demos=min"), "setting 'most'"),
        (dict(b=["ours-l", "segma"]), "compares a with one method"),
        (dict(section="E"), "section 'E' is not one of"),
        (dict(colour="red"), "unknown field(s) ['colour']"),
    ],
)
def test_bad_claims_are_refused_clearly(fields, message) -> None:
    with pytest.raises(ValueError) as info:
        parse_claims(_claim(**fields))
    assert message in str(info.value)


def test_note_for_unknown_claim_and_duplicate_ids_are_refused() -> None:
    with pytest.raises(ValueError, match="note for unknown claim 'nope'"):
        parse_claims({**_claim(), "note": [{"claim": "nope", "env": "driving", "text": "t"}]})
    with pytest.raises(ValueError, match="duplicate id"):
        parse_claims({"claim": _claim()["claim"] * 2})


def test_the_shipped_claims_file_parses_and_covers_the_issue() -> None:
    claims = load_claims()
    ids = {c.id for c in claims.claims}
    # the claims issue #15 names as missing from the direction table
    assert {"5-mono-oursl", "5-traj-oursl", "A-traj-jvl", "A-incons-jvl", "B-mono-extra"} <= ids
    assert {c.section for c in claims.claims} >= {"§5", "A", "B", "C"}
    assert set(claims.families) == {"§5", "A"}


def test_cli_writes_one_table_per_env(tmp_path, capsys) -> None:
    path = _main_csv(tmp_path)
    main([str(path), "--out-dir", str(tmp_path / "claims")])
    md = (tmp_path / "claims" / "driving.md").read_text()
    assert "| 5-mono-oursx | §5 |" in md and "no figure found" in md
    assert "not evaluated: no style_dims CSV" in md
    assert "driving.md:" in capsys.readouterr().out


def test_a_sweep_file_as_main_or_a_missing_file_is_refused(tmp_path) -> None:
    sweep = _n_demos_csv(tmp_path)
    with pytest.raises(ValueError, match="is a sweep file"):
        read_env(sweep)
    with pytest.raises(FileNotFoundError, match="no results file"):
        read_env(tmp_path / "absent.csv")


def test_missing_csv_is_not_evaluated() -> None:
    claim = Claim("x", "§5", "t", "s", "main", "monotonicity", "pecan", "higher", ("segma",))
    v = evaluate_claim(claim, None, 2, {})
    assert v.reproduced is None and v.why_not_evaluated == "no main CSV"


# every env with a committed reference comparison: (results file stem, env name)
COMMITTED_TABLES = (("driving", "driving"), ("robot_arm", "robot-arm"), ("polynomial_4", "polynomial-4"),
                    ("polynomial_5", "polynomial-5"), ("platforms", "platforms"),
                    ("polynomial_6", "polynomial-6"))


@pytest.mark.parametrize("stem, env", COMMITTED_TABLES)
def test_committed_table_is_up_to_date(stem, env) -> None:
    """results/claims/<env>.md is what the generator makes of the committed CSVs."""
    from pathlib import Path

    from study.benchmark.claims import claims_markdown

    root = Path(__file__).resolve().parents[2]
    results = read_env(root / "results" / f"{stem}.csv")
    claims = load_claims()
    md = claims_markdown(results, evaluate_env(results, claims), claims,
                         command=f"python -m study.benchmark.claims results/{stem}.csv")
    assert (root / "results" / "claims" / f"{env}.md").read_text() == md
    assert load_results(root / "results" / f"{stem}.csv")["env"].iloc[0] == env
