"""The benchmark's k-group tests against R 4.2.2 (car 3.1-1 for Levene; R calls in comments)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis.group_tests import (
    dunn_test,
    friedman_test,
    games_howell,
    kruskal_wallis,
    levene_test,
    welch_anova,
)

PLANT = pd.DataFrame({
    "value": [4.17, 5.58, 5.18, 6.11, 4.50, 4.61, 5.17, 4.53, 5.33, 5.14,
              4.81, 4.17, 4.41, 3.59, 5.87, 3.83, 6.03, 4.89, 4.32, 4.69,
              6.31, 5.12, 5.54, 5.50, 5.37, 5.29, 4.92, 6.15, 5.80, 5.26],
    "method": ["ctrl"] * 10 + ["trt1"] * 10 + ["trt2"] * 10,
    "seed": list(range(10)) * 3,
})  # fmt: skip  (R: PlantGrowth; d$seed <- rep(0:9, 3))
INSECT = pd.DataFrame({
    "value": [10, 7, 20, 14, 14, 12, 10, 23, 17, 20, 14, 13, 11, 17, 21, 11, 16, 14, 17, 17, 19,
              21, 7, 13, 0, 1, 7, 2, 3, 1, 2, 1, 3, 0, 1, 4, 3, 5, 12, 6, 4, 3, 5, 5, 5, 5, 2, 4,
              3, 5, 3, 5, 3, 6, 1, 1, 3, 2, 6, 4, 11, 9, 15, 22, 15, 16, 13, 10, 26, 26, 24, 13],
    "method": [s for s in "ABCDEF" for _ in range(12)],
    "seed": list(range(1, 13)) * 6,
})  # fmt: skip  (R: InsectSprays; d$block <- rep(1:12, 6))


def test_levene_matches_car() -> None:
    # R: car::leveneTest(weight ~ group, PlantGrowth): F(2, 27) = 1.11919, p = 0.34123
    r = levene_test(PLANT)
    assert (r.df1, r.df2) == (2, 27)
    assert r.statistic == pytest.approx(1.11919, abs=1e-5) and r.p == pytest.approx(0.34123, abs=1e-5)
    # R: car::leveneTest(count ~ spray, InsectSprays): F(5, 66) = 3.82136, p = 0.0042228
    r = levene_test(INSECT)
    assert r.statistic == pytest.approx(3.82136, abs=1e-5) and r.p == pytest.approx(0.0042228, abs=1e-7)


def test_welch_anova_matches_oneway_test() -> None:
    # R: oneway.test(weight ~ group, PlantGrowth, var.equal = FALSE)
    #    F = 5.1809724, num df = 2, denom df = 17.128419, p-value = 0.01739282
    r = welch_anova(PLANT)
    assert r.statistic == pytest.approx(5.1809724, abs=1e-6)
    assert r.df2 == pytest.approx(17.128419, abs=1e-5) and r.p == pytest.approx(0.01739282, abs=1e-8)
    # R: oneway.test(count ~ spray, InsectSprays, var.equal = FALSE)
    #    F = 36.065444, num df = 5, denom df = 30.042561, p-value = 7.999379e-12
    r = welch_anova(INSECT)
    assert r.statistic == pytest.approx(36.065444, abs=1e-5) and r.df2 == pytest.approx(30.042561, abs=1e-5)
    assert r.p == pytest.approx(7.999379e-12, rel=1e-5)


def test_games_howell_matches_ptukey_by_hand() -> None:
    # R (no Games-Howell in Debian's R packages, so by hand):
    #   va <- var(a)/length(a); vb <- var(b)/length(b); t <- (mean(b) - mean(a)) / sqrt(va + vb)
    #   df <- (va + vb)^2 / (va^2/(length(a) - 1) + vb^2/(length(b) - 1))
    #   ptukey(abs(t) * sqrt(2), k, df, lower.tail = FALSE)
    #   ctrl trt1 -0.371 -1.191260382 16.52358506 0.4745549222
    #   ctrl trt2  0.494  2.134020453 16.78576448 0.1128891769
    #   trt1 trt2  0.865  3.010098542 14.10356912 0.02370345474
    t = games_howell(PLANT)
    expected = [(-0.371, -1.191260382, 16.52358506, 0.4745549222),
                (0.494, 2.134020453, 16.78576448, 0.1128891769),
                (0.865, 3.010098542, 14.10356912, 0.02370345474)]
    for row, (diff, tt, df, p) in zip(t.itertuples(index=False), expected):
        assert row.diff == pytest.approx(diff, abs=1e-12) and row.t == pytest.approx(tt, abs=1e-8)
        assert row.df == pytest.approx(df, abs=1e-7) and row.p_adj == pytest.approx(p, abs=1e-7)


def test_kruskal_and_dunn_match_r() -> None:
    # R: kruskal.test(weight ~ group, PlantGrowth): chi-squared = 7.9882287, df = 2, p = 0.01842376
    r = kruskal_wallis(PLANT)
    assert r.statistic == pytest.approx(7.9882287, abs=1e-6) and r.p == pytest.approx(0.01842376, abs=1e-8)
    # R: kruskal.test(count ~ spray, InsectSprays): chi-squared = 54.691345, p = 1.510844e-10
    r = kruskal_wallis(INSECT)
    assert r.statistic == pytest.approx(54.691345, abs=1e-5) and r.p == pytest.approx(1.510844e-10, rel=1e-5)
    # R (Dunn by hand): r <- rank(x); N <- length(x); tt <- table(x)
    #   v <- N*(N+1)/12 - sum(tt^3 - tt)/(12*(N-1))
    #   z <- (mean(r[g==j]) - mean(r[g==i])) / sqrt(v*(1/n_i + 1/n_j)); p <- 2*pnorm(-abs(z))
    #   p.adjust(p, "holm"):  ctrl-trt1 z -1.117725454 holm 0.26368426789
    #                         ctrl-trt2 z  1.689289607 holm 0.18232788810
    #                         trt1-trt2 z  2.807015062 holm 0.01500087111
    d = dunn_test(PLANT)
    np.testing.assert_allclose(d["z"], [-1.117725454, 1.689289607, 2.807015062], atol=1e-8)
    np.testing.assert_allclose(d["p_adj"], [0.26368426789, 0.18232788810, 0.01500087111], atol=1e-9)


def test_friedman_matches_r() -> None:
    # R: friedman.test(weight ~ group | seed, d): chi-squared = 4.2, df = 2, p-value = 0.1224564
    r = friedman_test(PLANT)
    assert r.statistic == pytest.approx(4.2, abs=1e-9) and r.p == pytest.approx(0.1224564, abs=1e-7)
    assert (r.k, r.n) == (3, 10)
    # R: friedman.test(count ~ spray | block, d): chi-squared = 52.192118, df = 5, p = 4.926832e-10
    r = friedman_test(INSECT)
    assert r.statistic == pytest.approx(52.192118, abs=1e-5) and r.p == pytest.approx(4.926832e-10, rel=1e-5)


def test_group_tests_degenerate_input() -> None:
    flat = pd.DataFrame({"value": [1.0] * 6, "method": list("aaabbb"), "seed": [0, 1, 2] * 2})
    assert "without variance" in welch_anova(flat).message
    assert "all values are equal" in kruskal_wallis(flat).message
    assert "same value" in friedman_test(flat).message
    assert "no variance within any group" in levene_test(flat).message
    with pytest.raises(ValueError, match="Games-Howell not computed"):
        games_howell(flat)
    with pytest.raises(ValueError, match="Dunn test not computed"):
        dunn_test(flat)
    one = pd.DataFrame({"value": [1.0, 2.0], "method": ["a", "a"], "seed": [0, 1]})
    assert "fewer than 2 groups" in welch_anova(one).message
    gappy = PLANT[~((PLANT["method"] == "trt1") & (PLANT["seed"] < 8))]
    assert friedman_test(gappy).n == 2  # only seeds 8 and 9 are complete blocks
