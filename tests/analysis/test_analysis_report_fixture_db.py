"""The report from a small fixture database with known values: the key numbers appear in it."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from analysis.report import build_report
from study.protocols import study_domains

PECAN_ATTEMPTS = [2, 3, 4, 5]
APREL_ATTEMPTS = [4, 4, 7, 9]
PECAN_STYLE = [1.0, 2.0, 3.0, 6.0]  # style error of the last real attempt
APREL_STYLE = [3.0, 5.0, 4.0, 8.0]


def _report_md(out, db_url=None, benchmark_dir=None, domains=None) -> str:
    """Build the report into `out` (units from the shipped protocols' domains) and return its Markdown."""
    build_report(db_url=db_url, benchmark_dir=benchmark_dir, out_dir=out,
                 domains=study_domains() if domains is None else domains)
    return (out / "report.md").read_text(encoding="utf-8")


def _target(kit, n_real: int, last_error: float, status: str = "succeeded"):
    attempts = [kit.Att(style_error=50.0 + k) for k in range(n_real - 1)]
    attempts.append(kit.Att(style_error=last_error, success=status == "succeeded"))
    return kit.Tgt(attempts, status)


@pytest.fixture
def driving_db(make_db, kit):
    people = []
    for k in range(4):
        people.append(kit.Person(
            code=f"P{k + 1}",
            targets={
                "pecan": [_target(kit, PECAN_ATTEMPTS[k], PECAN_STYLE[k])],
                "aprel": [_target(kit, APREL_ATTEMPTS[k], APREL_STYLE[k])],
            },
            answers={"pecan": kit.answers_for("driving", 5 + k % 3),
                     "aprel": kit.answers_for("driving", 2 + k % 2)},
            preferred="pecan" if k < 3 else "aprel",
            simulated=(k == 3),
        ))
    # these two must be filtered out: their huge values would move every statistic
    for code, status, withdrawn in (("W1", "completed", True), ("I1", "in_progress", False)):
        people.append(kit.Person(
            code=code,
            targets={"pecan": [_target(kit, 30, 500.0)], "aprel": [_target(kit, 1, 0.0)]},
            answers={"pecan": kit.answers_for("driving", 1), "aprel": kit.answers_for("driving", 7)},
            preferred="aprel", status=status, withdrawn=withdrawn,
        ))
    return make_db("driving", ["pecan", "aprel"], people)


def test_report_contains_the_paired_statistics(driving_db, tmp_path) -> None:
    html = build_report(db_url=driving_db, out_dir=tmp_path / "out")
    md = (tmp_path / "out" / "report.md").read_text(encoding="utf-8")
    assert html.name == "report.html" and html.is_file()

    # attempts per target: means (SE) and the paired t-test of pecan - aprel
    a, b = np.array(PECAN_ATTEMPTS, float), np.array(APREL_ATTEMPTS, float)
    ref = stats.ttest_rel(a, b)
    assert f"{a.mean():.2f} ({a.std(ddof=1) / 2:.2f})" in md  # 3.50 (0.65)
    assert f"{b.mean():.2f} ({b.std(ddof=1) / 2:.2f})" in md  # 6.00 (1.22)
    assert f"t(3) = {ref.statistic:.2f}" in md  # -3.87
    assert f"| {ref.pvalue:.3f} |" in md
    d = a - b
    assert f"| {d.mean() / d.std(ddof=1):.2f} [" in md  # d_z [95 % CI]

    # style error of the LAST real attempt (the earlier 50+ errors must not leak in)
    s = stats.ttest_rel(PECAN_STYLE, APREL_STYLE)
    assert f"{np.mean(PECAN_STYLE):.2f} (" in md and f"t(3) = {s.statistic:.2f}" in md

    # filter stated, with the withdrawn and incomplete sessions counted and excluded
    assert "| driving | 6 | 1 | 1 | 4 | 1 |" in md
    assert "SIMULATED" in md
    assert "Withdrawn" in md and "not 'completed'" in md

    # preferences: 3 pecan, 1 aprel (the excluded sessions' answers not counted)
    assert "| pecan | 3 |" in md and "| aprel | 1 |" in md
    # practice attempts (99.0 style error, 9 tries) never count
    assert "99.00" not in md and "9.00 (" not in md


def test_report_scales_alpha_and_power(driving_db, tmp_path) -> None:
    md = _report_md(tmp_path / "out", db_url=driving_db)
    # answers_for makes every item of a scale agree, so the scale score is the base value
    pecan = np.array([5 + k % 3 for k in range(4)], float)
    aprel = np.array([2 + k % 2 for k in range(4)], float)
    ref = stats.ttest_rel(pecan, aprel)
    assert f"| Prefer | {pecan.mean():.2f} ({pecan.std(ddof=1) / 2:.2f})" in md
    assert f"t(3) = {ref.statistic:.2f}" in md
    # items agree perfectly: alpha = 1 per method (4 questionnaires each), Feldt CI [1, 1]
    assert "| 1.00 [1.000, 1.000] (n = 4) | 1.00 [1.000, 1.000] (n = 4) |" in md
    assert "| Learn |" in md  # driving asks Learn
    from analysis.power import paired_sample_size

    dz = (pecan - aprel).mean() / (pecan - aprel).std(ddof=1)
    assert f"| {paired_sample_size(dz).n_required} |" in md


def test_report_is_deterministic_and_self_contained(driving_db, tmp_path) -> None:
    one = build_report(db_url=driving_db, out_dir=tmp_path / "a").read_bytes()
    two = build_report(db_url=driving_db, out_dir=tmp_path / "b").read_bytes()
    assert one == two
    text = one.decode("utf-8")
    assert "<svg" in text and 'src="http' not in text and "<link" not in text
    md_a = (tmp_path / "a" / "report.md").read_text(encoding="utf-8")
    assert md_a == (tmp_path / "b" / "report.md").read_text(encoding="utf-8")
    assert (tmp_path / "a" / "figures" / "driving_performance.svg").is_file()
    assert "nan" not in md_a.lower()
    # the HTML carries the same numbers as the Markdown, escaped
    assert "t(3) = -3.87" in text and "<td>pecan − aprel</td>" in text


def test_degenerate_study_gives_messages_not_crashes(make_db, kit, tmp_path) -> None:
    # one participant only, and one with identical attempts for both methods
    people = [kit.Person(code="A", targets={"pecan": [_target(kit, 3, 1.0)],
                                             "segma": [_target(kit, 3, 2.0)]},
                         answers={"pecan": {"easy_pos_1": 5}})]
    url = make_db("robot", ["pecan", "segma"], people)
    md = _report_md(tmp_path / "out", db_url=url)
    assert "not computable: fewer than 2 complete pairs (n = 1)" in md
    assert "missing items left out" in md
    assert "No answers to the final question" in md
    assert "nan" not in md.lower()


def test_benchmark_blocked_tests_and_the_papers_anova_in_report(tmp_path) -> None:
    # PlantGrowth as a fake benchmark metric, d$seed <- rep(0:9, 3) the blocks; R:
    # summary(aov(weight ~ group, d)) F(2, 27) = 4.846, p = 0.01591;
    # friedman.test(weight ~ group | seed, d): chi-squared = 4.2, df = 2, p-value = 0.1224564
    weights = [4.17, 5.58, 5.18, 6.11, 4.50, 4.61, 5.17, 4.53, 5.33, 5.14,
               4.81, 4.17, 4.41, 3.59, 5.87, 3.83, 6.03, 4.89, 4.32, 4.69,
               6.31, 5.12, 5.54, 5.50, 5.37, 5.29, 4.92, 6.15, 5.80, 5.26]  # fmt: skip
    groups = ["ctrl"] * 10 + ["trt1"] * 10 + ["trt2"] * 10
    bench = tmp_path / "results"
    bench.mkdir()
    pd.DataFrame({"env": "toy", "method": groups, "run": list(range(10)) * 3, "seed": list(range(10)) * 3,
                  "metric": "weight", "value": weights}).to_csv(bench / "toy.csv", index=False)
    (bench / "broken.csv").write_text("a,b\n1,2\n", encoding="utf-8")
    md = _report_md(tmp_path / "out", benchmark_dir=bench)
    # the blocked primary disagrees with the paper's ANOVA here: shown, not hidden
    assert ("| weight | own (exploratory) | 3 | χ²(2) = 4.20, p = 0.122, 10 seeds | 0.122 | "
            "F(2, 27) = 4.85, p = 0.016, η² = 0.264 | DISAGREE: ANOVA significant, Friedman not |") in md
    assert "weight (own family, exploratory): no significant pair" in md
    pairs = pd.read_csv(tmp_path / "out" / "benchmark_pairwise.csv")
    row = pairs[(pairs["group1"] == "trt1") & (pairs["group2"] == "trt2")].iloc[0]
    assert row["diff"] == pytest.approx(0.865) and row["seed_pairs"] == 10
    # R: wilcox.test(w[g=="trt2"], w[g=="trt1"], paired=TRUE): V = 50, p = 0.01953125; Holm over the
    # metric's 3 pairs (its own family): p.adjust(c(0.375, 0.130859375, 0.01953125), "holm")[3] = 0.05859375
    assert row["wilcoxon_V"] == 50 and row["wilcoxon_p"] == pytest.approx(0.01953125)
    assert row["primary_p_adj"] == pytest.approx(0.05859375)
    assert row["primary_test"] == "Wilcoxon signed-rank, paired by seed"
    ctrl = pairs[(pairs["group1"] == "ctrl") & (pairs["group2"] == "trt1")].iloc[0]
    assert ctrl["diff"] == pytest.approx(-0.371)
    assert "broken.csv: missing column(s)" in md
    assert (tmp_path / "out" / "benchmark_codebook.csv").is_file()
    assert "metric(s) not in the codebook (analysis/benchmark_codebook.py): weight" in md


def test_nothing_given_is_a_clear_error(tmp_path) -> None:
    with pytest.raises(ValueError, match="nothing to report"):
        build_report(out_dir=tmp_path)
    with pytest.raises(ValueError, match="no database at"):
        build_report(db_url=f"sqlite:///{tmp_path / 'missing.sqlite'}", out_dir=tmp_path)
    with pytest.raises(ValueError, match="does not exist"):
        build_report(benchmark_dir=tmp_path / "nope", out_dir=tmp_path)


def test_cli_report_command(driving_db, tmp_path) -> None:
    from typer.testing import CliRunner

    from study.cli import app

    out = tmp_path / "cli"
    result = CliRunner().invoke(app, ["report", "--url", driving_db, "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert (out / "report.html").is_file() and "t(3) = -3.87" in (out / "report.md").read_text()
    bad = CliRunner().invoke(app, ["report", "--benchmark", str(tmp_path / "nope"), "--out", str(out)])
    assert bad.exit_code == 1 and "does not exist" in bad.output


def test_robot_study_previews_task_error_and_open_targets(make_db, kit, tmp_path) -> None:
    def tgt(previews: int, reals: int, task_error: float, status: str = "succeeded"):
        atts = [kit.Att(real=False, style_error=1.0) for _ in range(previews)]
        atts += [kit.Att(style_error=2.0, task_error=task_error) for _ in range(reals)]
        return kit.Tgt(atts, status)

    people = []
    for k in range(3):
        people.append(kit.Person(
            code=f"R{k}",
            targets={
                # two targets each: per-participant means are averaged over targets first
                "pecan": [tgt(k, 1, 1.0 + k), tgt(0, 1, 3.0 + k)],
                "segma": [tgt(2 * k + 1, 2, 4.0), tgt(1, 3, 6.0), tgt(9, 9, 99.0, status="open")],
            },
        ))
    url = make_db("robot", ["pecan", "segma"], people)
    md = _report_md(tmp_path / "out", db_url=url)
    # sim attempts: pecan per participant (k + 0) / 2 -> 0, .5, 1 -> M = 0.50
    assert "| Sim attempts per target | 0.50 (0.29) |" in md
    # segma per participant (2k + 1 + 1) / 2 -> 1, 2, 3 -> M = 2.00 (SE 0.58)
    assert "2.00 (0.58)" in md
    # task error of the last real attempt (cm): pecan (1+k + 3+k) / 2 -> 2, 3, 4; segma 5
    assert "| Task error (last attempt) (cm) | 3.00 (0.58) | 5.00 (0.00) |" in md
    # the units come from the domain given, not from the study id
    bare = _report_md(tmp_path / "bare", db_url=url, domains={})
    assert "| Task error (last attempt) | 3.00 (0.58) |" in bare and "(cm)" not in bare
    assert "3 target(s) still open in completed sessions were left out." in md
    assert "99.00" not in md


def test_benchmark_sweep_columns_make_their_own_groups(tmp_path) -> None:
    bench = tmp_path / "results"
    bench.mkdir()
    rows = []
    for dim, shift in ((1, 0.0), (2, 1.0), (3, 1.1)):
        for run in range(4):
            rows.append({"env": "driving", "method": "pecan", "run": run, "seed": run,
                         "style_dim": dim, "metric": "monotonicity", "value": shift + 0.1 * run})
    pd.DataFrame(rows).to_csv(bench / "sweep.csv", index=False)
    md = _report_md(tmp_path / "out", benchmark_dir=bench)
    pairs = pd.read_csv(tmp_path / "out" / "benchmark_pairwise.csv")
    first = pairs.iloc[0]
    assert (first["group1"], first["group2"]) == ("pecan (style_dim=1)", "pecan (style_dim=2)")
    assert first["diff"] == pytest.approx(1.0)
    assert "F(2, 9) = " in md and "duplicate" not in md


def test_constant_item_and_alpha_per_method(make_db, kit, tmp_path) -> None:
    # every pecan questionnaire answers prefer_pos_1 with 4: that item is constant for pecan, so
    # pecan's Prefer alpha is not computable (named), aprel's is; alpha is per method, n = 4 each
    people = []
    for k in range(4):
        pecan = kit.answers_for("driving", 3 + k)
        pecan["prefer_pos_1"] = 4
        people.append(kit.Person(
            code=f"C{k}", targets={"pecan": [_target(kit, 2 + k, 1.0 + k)],
                                   "aprel": [_target(kit, 4 + k % 2, 2.0)]},
            answers={"pecan": pecan, "aprel": kit.answers_for("driving", 2 + (k * 3) % 5)},
        ))
    md = _report_md(tmp_path / "out", db_url=make_db("driving", ["pecan", "aprel"], people))
    row = next(line for line in md.splitlines() if line.startswith("| Prefer |"))
    assert "not computable: constant item(s) prefer_pos_1" in row
    assert "1.00 [1.000, 1.000] (n = 4)" in row  # aprel: items agree, alpha 1
    assert "nan" not in md.lower()
