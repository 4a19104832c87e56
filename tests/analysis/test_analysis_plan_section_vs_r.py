"""The report's confirmatory section follows the registered plan (issue 34 item 5), on the
6-participant driving fixture of test_analysis_report_regression_vs_r.py.

R 4.2.2 on that fixture (its docstring gives the data):
    wilcox.test(pa, aa, paired = TRUE)$p.value                  0.05790726542  (attempts)
    t.test(comb_p, comb_a, paired = TRUE)$p.value               7.472761419e-05 (style error)
    p.adjust(c(0.05790726542, 7.472761419e-05), "holm")         0.05790726542 0.00014945522838
    p.adjust(c(0.05790726542, 7.472761419e-05), "bonferroni")   0.11581453084 0.00014945522838
"""

from __future__ import annotations

import datetime as dt
import math

import pytest
from sqlalchemy import create_engine
from sqlalchemy.orm import Session as OrmSession

from analysis.plan_section import corrected
from analysis.report import build_report
from db import models

PECAN_ATTEMPTS = [2, 3, 4, 5, 2, 3]
APREL_ATTEMPTS = [4, 4, 7, 9, 6, 3]
OFFSETS = {  # as test_analysis_report_regression_vs_r.py
    "pecan": ([(3, -1), (-2, 2), (4, -3), (1, 2), (-5, 1), (2, -4)],
              [(1, 0.5), (-1, 1), (2, -1), (0.5, 2), (-1.5, 1), (1, -0.5)]),
    "aprel": ([(6, -5), (-7, 6), (5, -8), (9, 3), (-4, 7), (8, -6)],
              [(3, 2), (-2, 3), (4, -2.5), (1, 4), (-3, 1.5), (2.5, -3)]),
}


def _target(kit, method: str, k: int):
    n = (PECAN_ATTEMPTS if method == "pecan" else APREL_ATTEMPTS)[k]
    d1, d2 = OFFSETS[method][0][k], OFFSETS[method][1][k]
    outcomes = (("highway", 50 + d1[0], 20 + d2[0]), ("intersection", 50 + d1[1], 20 + d2[1]))
    combined = sum(math.hypot(a, b) for a, b in zip(d1, d2)) / 2
    attempts = [kit.Att(style_error=50.0 + j) for j in range(n - 1)]
    attempts.append(kit.Att(style_error=combined, success=True, outcomes=outcomes))
    return kit.Tgt(attempts, "succeeded")


def _plan(correction: str, planned: int) -> dict:
    hyp = [
        {"id": "H1", "statement": "fewer attempts with PECAN", "dv": "attempts",
         "direction": "pecan < aprel", "test": "wilcoxon", "lower": "pecan", "higher": "aprel"},
        {"id": "H2", "statement": "smaller style error with PECAN", "dv": "style_error",
         "direction": "pecan < aprel", "test": "t", "lower": "pecan", "higher": "aprel"},
        {"id": "H3", "statement": "APReL more accurate", "dv": "scale:accurate",
         "direction": "pecan < aprel", "test": "t", "lower": "pecan", "higher": "aprel"},
    ]
    return {"hypotheses": hyp, "alpha": 0.05, "correction": correction,
            "sample_size": {"planned": planned, "power": 0.8, "basis": "estimate",
                            "pilot": {"source": "x", "hypothesis": "H1", "dz": -1.0,
                                      "ci": [-2.0, -0.1]}},
            "stopping_rule": "n reached"}


def _report(make_db, kit, tmp_path, correction: str, planned: int, frozen: bool,
            amend: bool = False, when: dt.datetime | None = None) -> str:
    people = [kit.Person(code=f"P{k + 1}", order=["pecan", "aprel"] if k % 2 == 0
                         else ["aprel", "pecan"],
                         targets={m: [_target(kit, m, k)] for m in ("pecan", "aprel")})
              for k in range(6)]
    url = make_db("driving", ["pecan", "aprel"], people)
    when = when or dt.datetime(2026, 12, 1, 9, 30, tzinfo=dt.timezone.utc)
    engine = create_engine(url)
    with OrmSession(engine) as s:
        s.add(models.RegisteredPlan(
            study_id="driving", plan=_plan(correction, planned), protocol={"id": "driving"},
            markdown="# plan\n", plan_hash="ab" * 32, protocol_hash="cd" * 32,
            registered_at=when, frozen_at=when + dt.timedelta(days=1) if frozen else None))
        if amend:
            s.add(models.PlanAmendment(
                study_id="driving", amended_at=when + dt.timedelta(days=3), reason="cap raised",
                changes=["attempt_limit"], old_plan_hash="ab" * 32, new_plan_hash="ef" * 32,
                old_protocol_hash="cd" * 32, new_protocol_hash="01" * 32))
        s.commit()
    engine.dispose()
    from study.protocols import study_domains

    build_report(db_url=url, out_dir=tmp_path / "out", domains=study_domains())
    return (tmp_path / "out" / "report.md").read_text(encoding="utf-8")


def _row(md: str, start: str) -> list[str]:
    lines = [line for line in md.splitlines() if line.startswith(f"| {start}")]
    assert lines, f"no row starting {start!r}"
    return [c.strip() for c in lines[0].strip("|").split("|")]


def test_corrections_match_p_adjust() -> None:
    p = [0.05790726542, 7.472761419e-05, float("nan")]
    assert corrected(p, "holm")[:2] == pytest.approx([0.05790726542, 0.00014945522838], rel=1e-9)
    assert corrected(p, "bonferroni")[:2] == pytest.approx([0.11581453084, 0.00014945522838],
                                                           rel=1e-9)
    assert math.isnan(corrected(p, "holm")[2]) and corrected(p, "none")[0] == p[0]


def test_confirmatory_section_opens_the_study_as_planned(make_db, kit, tmp_path) -> None:
    md = _report(make_db, kit, tmp_path, "holm", 6, frozen=True)
    head = md.index("### Confirmatory analysis (as registered)")
    assert head < md.index("### Exploratory analyses") < md.index("### Task performance")
    assert "frozen at the first enrollment, 2026-12-02 09:30 UTC" in md
    # H1: Wilcoxon as planned, V = 0, p = 0.0579 (Holm 0.0579): not supported at .05
    h1 = _row(md, "H1: fewer attempts")
    assert h1[5].startswith("-2.33 [")  # mean(pa - aa) = -14 / 6
    assert h1[3:] == ["Wilcoxon signed-rank", "6", h1[5], "V = 0.0", "0.058", "0.058",
                      "not supported (corrected p ≥ 0.05)"]
    # H2: paired t as planned, t(5) = -11.87, p = 7.47e-05, Holm 0.000149: supported
    h2 = _row(md, "H2: smaller style error")
    assert h2[6:] == ["t(5) = -11.87", "< 0.001", "< 0.001", "supported"]
    # H3: no questionnaire in the fixture: not testable, not counted by Holm
    h3 = _row(md, "H3: APReL more accurate")
    assert h3[-1].startswith("not testable: no data") and h3[8] == "—"
    assert "H3 could not be tested as planned" in md
    assert "Sample size:" not in md  # 6 analysed = 6 planned
    assert "not fixed before the data" not in md  # registered before the sessions were made


def test_bonferroni_unfrozen_plan_amendment_and_sample_size_are_deviations(
        make_db, kit, tmp_path) -> None:
    md = _report(make_db, kit, tmp_path, "bonferroni", 20, frozen=False, amend=True)
    assert _row(md, "H1: fewer attempts")[8] == "0.116"  # Bonferroni: 2 × 0.0579
    assert "NOT frozen" in md and "The plan was not frozen by an enrollment" in md
    assert "Sample size: 6 participant(s) analysed with both methods, fewer than the 20 planned." in md
    assert ("Amendment of 2026-12-04 09:30 UTC: cap raised (changed: attempt_limit; plan hash "
            "abababababab… → efefefefefef…)") in md


def test_study_without_plan_has_no_confirmatory_section(make_db, kit, tmp_path) -> None:
    url = make_db("driving", ["pecan", "aprel"], [kit.Person(
        code="P1", targets={m: [_target(kit, m, 0)] for m in ("pecan", "aprel")})])
    build_report(db_url=url, out_dir=tmp_path / "o")
    md = (tmp_path / "o" / "report.md").read_text(encoding="utf-8")
    assert "Confirmatory analysis" not in md and "Exploratory analyses" not in md



def test_plan_registered_after_the_data_is_a_deviation(make_db, kit, tmp_path) -> None:
    # the fixture's sessions are created at the real clock's now; a plan registered a year
    # later came after the data
    later = dt.datetime.now(dt.timezone.utc) + dt.timedelta(days=365)
    md = _report(make_db, kit, tmp_path, "holm", 6, frozen=True, when=later)
    assert f"The plan was registered {later:%Y-%m-%d %H:%M} UTC, after 6 session(s)" in md
    assert "it was not fixed before the data." in md
