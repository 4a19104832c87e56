"""Wilcoxon, Shapiro-Wilk, Holm, d_z CI and the Feldt CI against R 4.2.2 (R calls in comments)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.stats import (
    cohen_dz_ci,
    cronbach_alpha,
    feldt_ci,
    holm,
    shapiro_wilk,
    wilcoxon_signed_rank,
)

SLEEP_1 = [0.7, -1.6, -0.2, -1.2, -0.1, 3.4, 3.7, 0.8, 0.0, 2.0]  # R: sleep$extra[1:10]
SLEEP_2 = [1.9, 0.8, 1.1, 0.1, -0.1, 4.4, 5.5, 1.6, 4.6, 3.4]  # R: sleep$extra[11:20]
# R's ?wilcox.test example (Hollander & Wolfe depression scores): no ties, no zeros
DEP_X = [1.83, 0.50, 1.62, 2.48, 1.68, 1.88, 1.55, 3.06, 1.30]
DEP_Y = [0.878, 0.647, 0.598, 2.05, 1.06, 1.29, 1.06, 3.14, 1.29]
# attempts-like counts with ties and 3 zero differences
ATT_1 = [2, 3, 1, 2, 4, 2, 3, 1, 2, 2]
ATT_2 = [4, 3, 5, 6, 4, 2, 8, 3, 5, 4]
I60 = np.arange(1, 61)


def test_wilcoxon_ties_and_zeros_use_the_corrected_normal_approximation() -> None:
    # R: wilcox.test(sleep$extra[1:10], sleep$extra[11:20], paired = TRUE)
    #   V = 0, p-value = 0.009090698 (with continuity correction; warnings: ties, zeroes)
    r = wilcoxon_signed_rank(SLEEP_1, SLEEP_2)
    assert r.ok and r.statistic == 0 and r.p == pytest.approx(0.009090698, abs=1e-9)
    assert (r.n, r.n_nonzero, r.zeros, r.ties, r.exact) == (10, 9, 1, True, False)
    # R: wilcox.test(c(2,3,1,2,4,2,3,1,2,2), c(4,3,5,6,4,2,8,3,5,4), paired = TRUE)
    #   V = 0, p-value = 0.02130317618
    r = wilcoxon_signed_rank(ATT_1, ATT_2)
    assert r.statistic == 0 and r.p == pytest.approx(0.02130317618, abs=1e-10) and r.zeros == 3


def test_wilcoxon_exact_below_50_pairs_without_ties() -> None:
    # R: wilcox.test(x, y, paired = TRUE) on the depression data: V = 40, p-value = 0.0390625
    r = wilcoxon_signed_rank(DEP_X, DEP_Y)
    assert r.exact and r.statistic == 40 and r.p == pytest.approx(0.0390625, abs=1e-12)
    # R: wilcox.test(y, x, paired = TRUE): V = 5 (the positive ranks of y - x), same p
    r = wilcoxon_signed_rank(DEP_Y, DEP_X)
    assert r.statistic == 5 and r.p == pytest.approx(0.0390625, abs=1e-12)
    # R: a <- sin(1:60) * 3; b <- cos(1:60); wilcox.test(a[1:49], b[1:49], paired = TRUE)
    #   V = 620, p-value = 0.9449924876 (exact: 49 < 50)
    r = wilcoxon_signed_rank(np.sin(I60[:49]) * 3, np.cos(I60[:49]))
    assert r.exact and r.statistic == 620 and r.p == pytest.approx(0.9449924876, abs=1e-9)


def test_wilcoxon_normal_approximation_from_50_pairs() -> None:
    # R: wilcox.test(sin(1:60) * 3, cos(1:60), paired = TRUE): V = 961, p-value = 0.7376605886
    r = wilcoxon_signed_rank(np.sin(I60) * 3, np.cos(I60))
    assert not r.exact and not r.ties and r.statistic == 961
    assert r.p == pytest.approx(0.7376605886, abs=1e-9)
    # R: a <- ((1:60) * 37) %% 61 / 10; b <- ((1:60) * 11) %% 59 / 10 + 0.55
    #    wilcox.test(a, b, paired = TRUE): V = 796, p-value = 0.3830062124 (ties)
    r = wilcoxon_signed_rank((I60 * 37) % 61 / 10, (I60 * 11) % 59 / 10 + 0.55)
    assert r.ties and r.statistic == 796 and r.p == pytest.approx(0.3830062124, abs=1e-9)


@pytest.mark.parametrize(
    ("x", "y", "fragment"),
    [
        ([1.0], [2.0], "fewer than 2 complete pairs (n = 1)"),
        ([1.0, np.nan, 3.0], [2.0, 1.0, np.nan], "fewer than 2 complete pairs (n = 1)"),
        ([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], "all 3 differences are zero"),
        ([1.0, 2.0], [1.0], "unequal pairs"),
    ],
)
def test_wilcoxon_degenerate_input_is_not_computable(x, y, fragment) -> None:
    r = wilcoxon_signed_rank(x, y)
    assert not r.ok and fragment in r.message and np.isnan(r.p)


def test_shapiro_wilk_matches_r() -> None:
    # R: shapiro.test(sleep$extra[1:10] - sleep$extra[11:20]): W = 0.82987133, p = 0.03334161
    r = shapiro_wilk(np.subtract(SLEEP_1, SLEEP_2))
    assert r.ok and r.n == 10
    assert r.w == pytest.approx(0.82987133, abs=1e-7) and r.p == pytest.approx(0.03334161, abs=1e-7)
    # R: shapiro.test(x - y) on the depression data: W = 0.9213921177, p = 0.4038901076
    r = shapiro_wilk(np.subtract(DEP_X, DEP_Y))
    assert r.w == pytest.approx(0.9213921177, abs=1e-6) and r.p == pytest.approx(0.4038901076, abs=1e-6)
    # R: shapiro.test(c(2,3,1,2,4,2,3,1,2,2) - c(4,3,5,6,4,2,8,3,5,4)): W = 0.9011321, p = 0.2254472
    r = shapiro_wilk(np.subtract(ATT_1, ATT_2))
    assert r.w == pytest.approx(0.9011321159, abs=1e-6) and r.p == pytest.approx(0.225447153, abs=1e-6)


def test_shapiro_wilk_degenerate() -> None:
    assert "fewer than 3 values (n = 2)" in shapiro_wilk([1.0, 2.0, np.nan]).message
    assert "all values are equal" in shapiro_wilk([2.0, 2.0, 2.0]).message


def test_holm_matches_r_p_adjust() -> None:
    # R: p.adjust(c(0.006, 0.03, 0.2, 0.014, 0.5, 0.041, 0.0001, 0.9, 0.03), "holm")
    #   0.0480 0.1800 0.6000 0.0980 1.0000 0.1800 0.0009 1.0000 0.1800
    got = holm([0.006, 0.03, 0.2, 0.014, 0.5, 0.041, 0.0001, 0.9, 0.03])
    np.testing.assert_allclose(got, [0.048, 0.18, 0.6, 0.098, 1.0, 0.18, 0.0009, 1.0, 0.18], atol=1e-12)
    # R: p.adjust(c(0.01, NA, 0.04, 0.03), "holm") -> 0.03 NA 0.06 0.06 (NA not counted)
    got = holm([0.01, np.nan, 0.04, 0.03])
    assert np.isnan(got[1])
    np.testing.assert_allclose(got[[0, 2, 3]], [0.03, 0.06, 0.06], atol=1e-12)
    with pytest.raises(ValueError, match=r"in \[0, 1\]"):
        holm([0.5, 1.5])


def test_cohen_dz_ci_matches_r_noncentral_t() -> None:
    # R: d <- x - y; n <- length(d); t <- mean(d) / sd(d) * sqrt(n)
    #    lo <- uniroot(function(ncp) pt(t, n - 1, ncp) - 0.975, c(-50, 50), tol = 1e-12)$root
    #    hi <- uniroot(function(ncp) pt(t, n - 1, ncp) - 0.025, c(-50, 50), tol = 1e-12)$root
    #    c(mean(d) / sd(d), lo / sqrt(n), hi / sqrt(n))   (MBESS's / effectsize's method)
    cases = [
        (SLEEP_1, SLEEP_2, (-1.2845575626, -2.1180165140, -0.4146277564)),
        (DEP_X, DEP_Y, (1.0117918052, 0.1771476091, 1.8071690619)),
        (ATT_1, ATT_2, (-1.2131041265, -2.0247043560, -0.3651243284)),
    ]
    for x, y, (dz, lo, hi) in cases:
        r = cohen_dz_ci(np.subtract(x, y))
        assert r.ok
        assert r.dz == pytest.approx(dz, abs=1e-9)
        assert r.ci_low == pytest.approx(lo, abs=1e-7) and r.ci_high == pytest.approx(hi, abs=1e-7)
    assert "constant" in cohen_dz_ci([1.0, 1.0, 1.0]).message
    assert "fewer than 2" in cohen_dz_ci([1.0]).message


def test_cronbach_alpha_feldt_ci_unrounded_as_psych() -> None:
    # R: library(psych); A <- bfi[1:40, c("A1","A2","A3","A4","A5")]; A$A1 <- 7 - A$A1
    #    r <- alpha(A[complete.cases(A), ]); r$total$raw_alpha; r$feldt
    #    raw_alpha 0.588415918, Feldt lower.ci 0.3454270278, upper.ci 0.7601560042 (n = 40, k = 5)
    data = pd.read_csv(Path(__file__).with_name("psych_bfi_agreeableness_40.csv"))
    r = cronbach_alpha(data)
    assert (r.n, r.k) == (40, 5)
    assert r.alpha == pytest.approx(0.588415918, abs=1e-9)
    assert r.ci_low == pytest.approx(0.3454270278, abs=1e-9)
    assert r.ci_high == pytest.approx(0.7601560042, abs=1e-9)
    # R: psych::alpha(data.frame(q1=c(1,2,4,5,6), q2=c(2,2,5,4,7), q3=c(1,3,3,5,6)))$feldt
    #    lower.ci 0.7743060537, alpha 0.9553314121, upper.ci 0.9950255373
    lo, hi = feldt_ci(0.9553314121, 5, 3)
    assert lo == pytest.approx(0.7743060537, abs=1e-9) and hi == pytest.approx(0.9950255373, abs=1e-9)


def test_cronbach_alpha_constant_item_is_not_computable() -> None:
    data = pd.DataFrame({"a": [1.0, 2.0, 3.0, 4.0], "b": [2.0, 2.0, 2.0, 2.0], "c": [1, 3, 3, 5]})
    r = cronbach_alpha(data)
    assert not r.ok and "constant item(s) b" in r.message and np.isnan(r.alpha)


def test_cohen_dz_ci_far_in_the_tail_does_not_fail() -> None:
    # A large effect (t = -20.3, 19 df) once made scipy's nct.cdf return NaN inside the root
    # search and the report crash. R 4.2.2:
    #   d <- c(-3.29,-3.52,-2.82,-3.31,-3.88,-3.07,-2.23,-2.55,-4.03,-4.54,-3.96,-3.36,-5.49,-3.6,
    #          -4.52,-4.06,-3.89,-3.68,-3.03,-2.46); n <- length(d); t <- mean(d)/sd(d)*sqrt(n)
    #   f <- function(ncp, p) pt(t, n-1, ncp) - p
    #   uniroot(f, c(t-40, t+40), p=0.975, tol=1e-12)$root / sqrt(n)   # -6.0316434371
    #   uniroot(f, c(t-40, t+40), p=0.025, tol=1e-12)$root / sqrt(n)   # -3.0376814615
    from analysis.stats import cohen_dz_ci

    d = [-3.29, -3.52, -2.82, -3.31, -3.88, -3.07, -2.23, -2.55, -4.03, -4.54, -3.96, -3.36, -5.49, -3.6,
         -4.52, -4.06, -3.89, -3.68, -3.03, -2.46]
    res = cohen_dz_ci(d)
    assert res.dz == pytest.approx(-4.5405665533, abs=1e-9)
    assert res.ci_low == pytest.approx(-6.0316434371, abs=1e-8)
    assert res.ci_high == pytest.approx(-3.0376814615, abs=1e-8)
