"""Report regression on a fixture database: every new statistic of the study section as R gives it.

Fixture: 6 participants of the driving study, orders alternating (P1 pecan first, P2 aprel first,
...), one test target per method, all succeeded; the last real attempt measured in two tasks.
The R script that produced the numbers (R 4.2.2, lme4 1.1-31, geepack 1.3.9, pwr 1.3-0):

    pa <- c(2,3,4,5,2,3); aa <- c(4,4,7,9,6,3)                     # real attempts
    d1p, d2p, d1a, d2a <- the (achieved - target) offsets below, one column per task
    e1 <- rowMeans(abs(d1)); e2 <- rowMeans(abs(d2)); comb <- rowMeans(sqrt(d1^2 + d2^2))
    per DV: t.test(x, y, paired = TRUE); wilcox.test(x, y, paired = TRUE)
    primary as declared in analysis/primary_tests.toml (attempts, success: Wilcoxon; errors: t);
    p.adjust(primaries, "holm")
    lmer(value ~ method_c * period_c + (1 | participant)); geeglm(value ~ method_c + period_c,
         id = participant, family = poisson, corstr = "exchangeable")
"""

from __future__ import annotations

import math

import pytest

from analysis.report import build_report
from study.protocols import study_domains

PECAN_ATTEMPTS = [2, 3, 4, 5, 2, 3]
APREL_ATTEMPTS = [4, 4, 7, 9, 6, 3]
# offsets from the target (50 km/h, 20 ft) of the last attempt: (highway, intersection) per person
OFFSETS = {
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


@pytest.fixture
def crossover_md(make_db, kit, tmp_path) -> str:
    people = []
    for k in range(6):
        people.append(kit.Person(
            code=f"P{k + 1}", order=["pecan", "aprel"] if k % 2 == 0 else ["aprel", "pecan"],
            targets={m: [_target(kit, m, k)] for m in ("pecan", "aprel")},
        ))
    url = make_db("driving", ["pecan", "aprel"], people)
    build_report(db_url=url, out_dir=tmp_path / "out", domains=study_domains())
    return (tmp_path / "out" / "report.md").read_text(encoding="utf-8")


def _row(md: str, start: str) -> list[str]:
    lines = [line for line in md.splitlines() if line.startswith(f"| {start}")]
    assert lines, f"no row starting {start!r}"
    return [c.strip() for c in lines[0].strip("|").split("|")]


def test_declared_primary_tests_and_holm_match_r(crossover_md) -> None:
    md = crossover_md
    # attempts: Wilcoxon declared primary; t = -3.5, p = 0.01728443179 (sensitivity);
    # Wilcoxon V = 0, p = 0.05790726542 (zero difference dropped, ties: normal approximation)
    # Holm over the primaries of the family (attempts, combined style error; success is not
    # computable): p.adjust(c(0.05790726542, 7.472761419e-05), "holm") = 0.05790726542 0.0001494552284;
    # the per-dimension style errors, the combined one's components, a family of their own:
    # p.adjust(c(1.080522055e-04, 1.509914576e-04), "holm") = 0.000216104411 0.000216104411
    row = _row(md, "Attempts per target | pecan − aprel")
    assert row[4:10] == ["t(5) = -3.50", "0.017", "0.0", "0.058", "Wilcoxon", "0.058"]
    assert "1 zero difference(s) dropped" in row[10]
    # style error combined: t = -11.87055406 p = 7.47e-05 (t declared primary); Holm 0.0001495
    row = _row(md, "Style error (last attempt) (km/h & ft, Euclidean) | pecan − aprel")
    assert row[3].startswith("-4.08 [") and row[4] == "t(5) = -11.87"
    assert row[8:10] == ["paired t", "< 0.001"]
    assert "Shapiro" not in md  # no normality pre-test picks the test
    # per dimension, in its own unit: speed M 2.50 vs 6.17 km/h (t = -11), distance 1.08 vs 2.62 ft
    assert "| Style error, max speed (last attempt) (km/h) | 2.50 (" in md
    assert "| Style error, min gap (last attempt) (ft) | 1.08 (" in md
    assert _row(md, "Style error, max speed (last attempt) (km/h) | pecan")[4] == "t(5) = -11.00"
    assert _row(md, "Style error, min gap (last attempt) (ft) | pecan")[4] == "t(5) = -10.26"
    # success: every target succeeded -> all differences zero -> not computable, not in the family
    row = _row(md, "Success rate | pecan − aprel")
    assert "not computable: the differences are constant (all 0)" in row[-1]
    assert "all 3 paired comparisons" in md and "(2 computable); the 2 per-dimension style errors" in md
    assert "nan" not in md.lower()


def test_effect_size_ci_and_power_at_the_bound_match_r(crossover_md) -> None:
    # d_z = -1.428869017 [-2.574054017, -0.2256224332];
    # pwr.t.test(d = -0.2256224332, power = .8, type = "paired")$n = 156.1165936 -> 157;
    # pwr.t.test(d = -1.428869017, ...)$n = 6.029300502 -> 7
    row = _row(crossover_md, "Attempts per target | pecan − aprel | -1.43")
    assert row[2] == "-1.43 [-2.57, -0.23]"
    assert row[3] == "7" and row[4] == "157 (d_z = -0.23)"
    row = _row(crossover_md, "Success rate | pecan − aprel | not computable")
    assert "constant" in row[2]


def test_mixed_model_and_count_model_match_r(crossover_md) -> None:
    # lmerTest::lmer(value ~ method_c * period_c + (1 | participant)); contest(m, diag(4),
    #   joint = FALSE, confint = TRUE): method_c -2.333333 [-4.18429673289, -0.482369933774]
    #   df 4.00000000733 t -3.500000004858 p 0.02489616327652; period_c 0.666667 t 1.0 p 0.3739;
    #   method_c:period_c 0.666667 [-7.40149578077, 8.734829114098] df 4.0 t 0.2294 p 0.8298
    row = _row(crossover_md, "Attempts per target | -2.33")
    assert row[1] == "-2.33 [-4.18, -0.48]" and row[2] == "t(4.0) = -3.50, p = 0.025"
    assert row[3].startswith("0.67 [") and row[4] == "t(4.0) = 1.00, p = 0.374"
    assert row[5] == "0.67 [-7.40, 8.73]" and row[6] == "t(4.0) = 0.23, p = 0.830"
    assert row[7] == "6" and "singular" not in row[8]  # isSingular(m) FALSE, theta 1.3693
    # geeglm: method_c -0.5565546321 -> rate ratio exp() = 0.5731804834, p = 7.848943717e-11;
    #         period_c 0.1686219096 -> 1.1836725191, p = 0.1618768356.
    # With 6 clusters of 2 observations the working correlation's estimate differs between
    # geepack (its own estimating equation for alpha) and statsmodels (moment estimator with
    # n_pairs - p): the method ratio agrees to 2 decimals (0.57), the period ratio is 1.19
    # (p = 0.137) here against geepack's 1.18 (p = 0.162). On 12 clusters of 8 targets the two
    # agree to 1e-4 (tests/analysis/test_analysis_crossover_vs_r.py).
    assert "| method (pecan / aprel) | 0.57 [" in crossover_md and "| < 0.001 |" in crossover_md
    assert "| period (2 / 1) | 1.19 [" in crossover_md and "| 0.137 |" in crossover_md
    assert "No attempt limit; 0 of 12 targets ended at the cap" in crossover_md


def test_carryover_and_first_period_sensitivity_match_r(crossover_md) -> None:
    # sequence term = lmerTest's method_c:period_c (above): 0.67 [-7.40, 8.73], t(4.0) = 0.23,
    # p = 0.830. First period only: pecan started P1, P3, P5 (2, 4, 2 attempts), aprel P2, P4, P6
    # (4, 9, 3): R: t.test(c(2, 4, 2), c(4, 9, 3)): t = -1.3522468076, df = 2.5076765609,
    # p = 0.2853052333, CI [-9.7005656917, 4.3672323583]
    md = crossover_md
    assert "Carry-over. In a two-sequence crossover" in md
    row = _row(md, "Attempts per target | 0.67 [")
    assert row[1] == "0.67 [-7.40, 8.73]; t(4.0) = 0.23, p = 0.830"
    assert row[2].startswith("no evidence of carry-over")
    assert row[3:6] == ["-2.67 [-9.70, 4.37]", "t(2.5) = -1.35, p = 0.285", "3, 3"]
    assert row[6] == "-2.33; t(4.0) = -3.50, p = 0.025"
    # the crossover says p = .025, the first period p = .285: the report says they disagree
    assert ("Attempts per target: The crossover method effect and the first-period comparison "
            "disagree (significant in the crossover only)") in md
