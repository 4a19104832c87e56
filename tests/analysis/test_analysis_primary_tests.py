"""The primary paired test of each measure is declared in data, never picked from the data."""

from __future__ import annotations

import pytest

from analysis.dvs import DVS
from analysis.paired import (
    declared_primary_tests,
    paired_comparison,
    primary_for,
)


def test_every_measure_has_a_declared_primary_test() -> None:
    declared = declared_primary_tests()
    for column, _ in DVS:
        assert declared[column] in ("t", "wilcoxon")
    assert declared["scale"] == "t" and declared["attempts"] == "wilcoxon"


def test_the_declared_test_is_primary_whatever_the_data_look_like() -> None:
    # 3 pairs: a Shapiro-Wilk pre-test would "pass" (W = 1 for equally spaced differences) and
    # pick t; the declared Wilcoxon stays primary (R: wilcox.test(c(3, 5, 7), c(1, 2, 3),
    # paired = TRUE)$p.value = 0.25; t.test(..., paired = TRUE)$p.value = 0.03509871865)
    c = paired_comparison([3.0, 5.0, 7.0], [1.0, 2.0, 3.0], "pecan", "aprel", primary="wilcoxon")
    assert c.primary == "wilcoxon" and c.p_primary == pytest.approx(0.25)
    assert c.test.p == pytest.approx(0.03509871865, abs=1e-9)  # reported as sensitivity
    t = paired_comparison([3.0, 5.0, 7.0], [1.0, 2.0, 3.0], "pecan", "aprel", primary="t")
    assert t.p_primary == pytest.approx(0.03509871865, abs=1e-9)
    with pytest.raises(ValueError, match="unknown primary test 'anova'"):
        paired_comparison([1.0, 2.0], [2.0, 1.0], "a", "b", primary="anova")


def test_a_bad_declaration_is_refused(tmp_path) -> None:
    bad = tmp_path / "primary.toml"
    bad.write_text('[primary]\nattempts = "welch"\n', encoding="utf-8")
    with pytest.raises(ValueError, match=r"unknown test\(s\) \{'attempts': 'welch'\}"):
        declared_primary_tests(bad)
    bad.write_text("attempts = 't'\n", encoding="utf-8")
    with pytest.raises(ValueError, match="no \\[primary\\] table"):
        declared_primary_tests(bad)
    with pytest.raises(ValueError, match="no primary test declared for measure 'speed'"):
        primary_for("speed", {"attempts": "t"})
