"""analysis.stats against published R outputs (R calls in the comments) and its degenerate cases."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from analysis.power import paired_sample_size
from analysis.stats import cronbach_alpha, one_way_anova, paired_ttest, tukey_hsd

# R: datasets::sleep (extra by group; ID 1..10 in both groups)
SLEEP_1 = [0.7, -1.6, -0.2, -1.2, -0.1, 3.4, 3.7, 0.8, 0.0, 2.0]
SLEEP_2 = [1.9, 0.8, 1.1, 0.1, -0.1, 4.4, 5.5, 1.6, 4.6, 3.4]

# R: datasets::PlantGrowth
PLANT = pd.DataFrame(
    {
        "weight": [4.17, 5.58, 5.18, 6.11, 4.50, 4.61, 5.17, 4.53, 5.33, 5.14,
                   4.81, 4.17, 4.41, 3.59, 5.87, 3.83, 6.03, 4.89, 4.32, 4.69,
                   6.31, 5.12, 5.54, 5.50, 5.37, 5.29, 4.92, 6.15, 5.80, 5.26],
        "group": ["ctrl"] * 10 + ["trt1"] * 10 + ["trt2"] * 10,
    }
)  # fmt: skip


def test_paired_ttest_matches_r_sleep() -> None:
    # R: t.test(sleep$extra[1:10], sleep$extra[11:20], paired = TRUE)
    #   t = -4.0621, df = 9, p-value = 0.002833
    #   95 percent confidence interval: -2.4598858 -0.7001142; mean difference -1.58
    r = paired_ttest(SLEEP_1, SLEEP_2)
    assert r.ok and r.message is None and r.n == 10
    assert r.t == pytest.approx(-4.0621, abs=1e-4)
    assert r.dof == 9
    assert r.p == pytest.approx(0.002833, abs=1e-6)
    assert r.mean_diff == pytest.approx(-1.58)
    assert r.ci_low == pytest.approx(-2.4598858, abs=1e-7)
    assert r.ci_high == pytest.approx(-0.7001142, abs=1e-7)
    # d_z = mean(d) / sd(d); R: mean(d) / sd(d) = -1.284558 (sd(d) = 1.229995)
    assert r.cohen_dz == pytest.approx(-1.58 / 1.2299955, abs=1e-6)
    assert r.cohen_dz == pytest.approx(r.t / np.sqrt(10))


def test_paired_ttest_sign_is_x_minus_y() -> None:
    r = paired_ttest(SLEEP_2, SLEEP_1)
    assert r.t > 0 and r.mean_diff == pytest.approx(1.58) and r.cohen_dz > 0
    assert r.ci_low == pytest.approx(0.7001142, abs=1e-7)


def test_paired_ttest_drops_incomplete_pairs_like_r() -> None:
    # R drops pairs with an NA in either member (complete cases) before a paired test
    x = SLEEP_1 + [np.nan, 1.0]
    y = SLEEP_2 + [2.0, np.nan]
    r = paired_ttest(x, y)
    assert r.n == 10 and r.t == pytest.approx(-4.0621, abs=1e-4)


@pytest.mark.parametrize(
    ("x", "y", "fragment"),
    [
        ([1.0, 2.0, 3.0], [1.0, 2.0], "unequal pairs: x has 3 values, y has 2"),
        ([1.0], [2.0], "fewer than 2 complete pairs (n = 1)"),
        ([1.0, np.nan], [2.0, 3.0], "fewer than 2 complete pairs (n = 1)"),
        ([], [], "fewer than 2 complete pairs (n = 0)"),
        ([1.0, 2.0, 3.0], [0.5, 1.5, 2.5], "differences are constant (all 0.5)"),
    ],
)
def test_paired_ttest_degenerate_input_has_a_message(x, y, fragment) -> None:
    r = paired_ttest(x, y)
    assert not r.ok and fragment in r.message
    assert np.isnan(r.t) and np.isnan(r.p)


def test_one_way_anova_matches_r_plantgrowth() -> None:
    # R: summary(aov(weight ~ group, data = PlantGrowth))
    #   group 2 3.766 1.8832 4.846 0.01591 *; Residuals 27 10.492 0.3886
    r = one_way_anova(PLANT, dv="weight", between="group")
    assert r.ok and (r.df_between, r.df_within, r.n) == (2, 27, 30)
    assert r.f == pytest.approx(4.846, abs=1e-3)
    assert r.p == pytest.approx(0.01591, abs=1e-5)
    assert r.eta_sq == pytest.approx(3.76634 / (3.76634 + 10.49209), abs=1e-5)


def test_one_way_anova_unbalanced_agrees_with_scipy() -> None:
    df = PLANT.drop(index=[0, 1, 2, 25]).reset_index(drop=True)
    r = one_way_anova(df, dv="weight", between="group")
    ref = sps.f_oneway(*[g["weight"].to_numpy() for _, g in df.groupby("group")])
    assert r.f == pytest.approx(ref.statistic) and r.p == pytest.approx(ref.pvalue)
    assert (r.df_between, r.df_within) == (2, 23)


def test_one_way_anova_degenerate_and_bad_columns() -> None:
    one = pd.DataFrame({"value": [1.0, 2.0], "method": ["a", "a"]})
    assert "fewer than 2 groups" in one_way_anova(one).message
    tiny = pd.DataFrame({"value": [1.0, 2.0], "method": ["a", "b"]})
    assert "no within-group degrees of freedom" in one_way_anova(tiny).message
    flat = pd.DataFrame({"value": [1.0, 1.0, 2.0, 2.0], "method": ["a", "a", "b", "b"]})
    assert "no variance within any group" in one_way_anova(flat).message
    with pytest.raises(ValueError, match=r"column\(s\) \['score'\] not in the data"):
        one_way_anova(flat, dv="score")


def test_tukey_hsd_matches_r_plantgrowth_with_r_sign() -> None:
    # R: TukeyHSD(aov(weight ~ group, data = PlantGrowth))
    #             diff        lwr       upr     p adj
    #   trt1-ctrl -0.371 -1.0622161 0.3202161 0.3908711
    #   trt2-ctrl  0.494 -0.1972161 1.1852161 0.1979960
    #   trt2-trt1  0.865  0.1737839 1.5562161 0.0120064
    t = tukey_hsd(PLANT, dv="weight", between="group")
    assert list(t.columns) == ["group1", "group2", "diff", "ci_low", "ci_high", "p_adj"]
    expected = [
        ("ctrl", "trt1", -0.371, -1.0622161, 0.3202161, 0.3908711),
        ("ctrl", "trt2", 0.494, -0.1972161, 1.1852161, 0.1979960),
        ("trt1", "trt2", 0.865, 0.1737839, 1.5562161, 0.0120064),
    ]
    for row, (g1, g2, diff, lo, hi, p) in zip(t.itertuples(index=False), expected):
        assert (row.group1, row.group2) == (g1, g2)
        assert row.diff == pytest.approx(diff, abs=1e-9)
        assert row.ci_low == pytest.approx(lo, abs=1e-7)
        assert row.ci_high == pytest.approx(hi, abs=1e-7)
        assert row.p_adj == pytest.approx(p, abs=1e-6)


def test_tukey_hsd_degenerate_raises_a_clear_error() -> None:
    one = pd.DataFrame({"value": [1.0, 2.0, 3.0], "method": ["a"] * 3})
    with pytest.raises(ValueError, match="Tukey HSD not computed: fewer than 2 groups"):
        tukey_hsd(one)


# A hand data set: 5 respondents x 3 items.
HAND = pd.DataFrame(
    {"q1": [1, 2, 4, 5, 6], "q2": [2, 2, 5, 4, 7], "q3": [1, 3, 3, 5, 6]}, dtype=float
)


def test_cronbach_alpha_matches_closed_form_and_feldt_ci() -> None:
    # No R here: closed form alpha = k/(k-1) * (1 - sum(var_i) / var(total)) and Feldt's CI
    # 1 - (1 - alpha) * F_{.975 / .025}(n - 1, (n - 1)(k - 1)), computed independently.
    k, n = 3, 5
    item_vars = HAND.var(ddof=1).sum()
    total_var = HAND.sum(axis=1).var(ddof=1)
    alpha = k / (k - 1) * (1 - item_vars / total_var)
    lo = 1 - (1 - alpha) * sps.f.ppf(0.975, n - 1, (n - 1) * (k - 1))
    hi = 1 - (1 - alpha) * sps.f.ppf(0.025, n - 1, (n - 1) * (k - 1))
    r = cronbach_alpha(HAND)
    assert r.ok and (r.n, r.k) == (5, 3)
    assert r.alpha == pytest.approx(alpha, abs=1e-12)
    assert r.ci_low == pytest.approx(lo, abs=5e-4) and r.ci_high == pytest.approx(hi, abs=5e-4)


def test_cronbach_alpha_matches_psych_listwise_as_cited_by_pingouin() -> None:
    # psych::alpha(data, use = "complete.obs") on pingouin's "cronbach_wide_missing" data:
    # raw_alpha 0.8016949 (the psych output pingouin's docs cite). pingouin's own CI for this call
    # ([0.581, 0.933]) uses n including the dropped rows; ours uses the complete-case n.
    import pingouin as pg

    data = pg.read_dataset("cronbach_wide_missing")
    r = cronbach_alpha(data)
    assert r.alpha == pytest.approx(0.8016949, abs=1e-7)
    n, k = len(data.dropna()), data.shape[1]
    assert r.n == n
    lo = 1 - (1 - r.alpha) * sps.f.ppf(0.975, n - 1, (n - 1) * (k - 1))
    assert r.ci_low == pytest.approx(lo, abs=5e-4) and r.ci_low < 0.581


def test_cronbach_alpha_degenerate_cases() -> None:
    assert "fewer than 2 items" in cronbach_alpha(HAND[["q1"]]).message
    assert "fewer than 2 complete respondents" in cronbach_alpha(HAND.iloc[:1]).message
    flat = pd.DataFrame({"a": [3.0, 3.0, 3.0], "b": [4.0, 4.0, 4.0]})
    assert "no variance" in cronbach_alpha(flat).message
    with_gap = HAND.copy()
    with_gap.loc[0, "q2"] = np.nan
    assert cronbach_alpha(with_gap).n == 4  # listwise


def test_paired_sample_size_matches_r_pwr() -> None:
    # R: pwr::pwr.t.test(d = 0.5, sig.level = 0.05, power = 0.8, type = "paired") -> n = 33.36713
    r = paired_sample_size(0.5)
    assert r.n_exact == pytest.approx(33.36713, abs=1e-4) and r.n_required == 34
    # the sign of d_z does not matter; R: pwr.t.test(d = 1, power = .8, type = "paired") -> 9.937864
    assert paired_sample_size(-1.0).n_exact == pytest.approx(9.937864, abs=1e-3)
    assert paired_sample_size(50.0).n_required == 2
    # large effects: monotone in d_z even where statsmodels' power is NaN (scipy nct underflow);
    # power(d = 7.12, n = 2) = 0.570 (< .8, upper tail of scipy's noncentral t) -> n = 3
    needed = [paired_sample_size(d).n_required for d in (4.0, 5.0, 6.0, 6.58, 7.12, 10.0, 11.26, 22.0)]
    assert needed == sorted(needed, reverse=True) and needed[4] == 3 and needed[-1] == 2
    assert "zero" in paired_sample_size(0.0).message
    assert not paired_sample_size(float("nan")).ok
