"""The crossover mixed model and the attempts GEE against R (lme4 1.1-31, lmerTest 3.1-3, geepack 1.3.9)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.crossover import (
    attempts_gee,
    carryover_agreement,
    crossover_mixed_model,
    effect_coded,
    first_period_comparison,
)
from analysis.satterthwaite import fit_random_intercept

HERE = Path(__file__).parent


def test_mixed_model_matches_lmer() -> None:
    # R: d <- read.csv("crossover_fixture.csv")
    #    d$method_c <- ifelse(d$method == "pecan", .5, -.5); d$period_c <- ifelse(d$period == 1, -.5, .5)
    #    summary(lme4::lmer(value ~ method_c * period_c + (1 | participant), d, REML = TRUE))$coefficients
    #                        Estimate   Std. Error
    #    method_c          -1.1505000000 0.3006626106
    #    period_c           0.6991666667 0.3006626106
    #    method_c:period_c  1.6883333333 1.0527749899
    d = pd.read_csv(HERE / "crossover_fixture.csv")
    r = crossover_mixed_model(d, "pecan", "aprel")
    assert r.ok and (r.n_participants, r.n_obs) == (12, 24)
    assert r.method.estimate == pytest.approx(-1.1505, abs=1e-8)
    assert r.method.se == pytest.approx(0.3006626106, abs=1e-5)
    assert r.period.estimate == pytest.approx(0.6991666667, abs=1e-8)
    assert r.period.se == pytest.approx(0.3006626106, abs=1e-5)
    assert r.interaction.estimate == pytest.approx(1.6883333333, abs=1e-8)
    assert r.interaction.se == pytest.approx(1.0527749899, abs=1e-5)
    # lmerTest: contest(m, diag(4), joint = FALSE, confint = TRUE) (Satterthwaite df, t-based):
    #    method_c          df 10.00000001  p 3.33763582316e-03  CI [-1.82041743, -0.48058257]
    #    period_c          df 10.00000001  p 4.23796938353e-02
    #    method_c:period_c df  9.99999998  p 1.39862311793e-01  CI [-0.65739288, 4.03405955]
    #    isSingular(m) FALSE, getME(m, "theta") 1.01615792449
    for e, p in ((r.method, 3.33763582316e-03), (r.period, 4.23796938353e-02),
                 (r.interaction, 1.39862311793e-01)):
        assert e.df == pytest.approx(10.0, abs=1e-4)
        assert e.p == pytest.approx(p, abs=1e-6)
        assert e.z == pytest.approx(e.estimate / e.se)
    assert (r.method.ci_low, r.method.ci_high) == pytest.approx((-1.82041743, -0.48058257), abs=1e-5)
    assert (r.interaction.ci_low, r.interaction.ci_high) == pytest.approx(
        (-0.65739288, 4.03405955), abs=1e-5)
    assert not r.singular
    assert r.participant_variance == pytest.approx((1.01615792449 * 0.736469980773) ** 2, rel=1e-5)


def test_satterthwaite_df_match_lmertest_on_unbalanced_data() -> None:
    # participant P01 without its first observation (non-integer df):
    # R: m3 <- lmerTest::lmer(value ~ method_c * period_c + (1 | participant), d[-3, ])
    #    contest(m3, diag(4), joint = FALSE, confint = TRUE)
    #      Estimate           Std. Error        df                lower             upper
    #    1  4.263206053431  0.272082254082  10.20471033362   3.6586134276778   4.867798679185
    #    2 -1.219745440196  0.310010321079   9.64171666695  -1.9139865891532  -0.525504291238
    #    3  0.629921226471  0.310010321079   9.64171666693  -0.0643199224867   1.324162375429
    #    4  1.826824213725  1.088329016328  10.20471033378  -0.5915462892838   4.245194716733
    #    Pr(>|t|): 1.80431027287e-08 3.00383843612e-03 7.06240639280e-02 1.23552172924e-01
    #    getME(m3, "theta") 1.05833522827; sigma(m3) 0.731916813242; REMLcrit(m3) 60.3770396088
    d = effect_coded(pd.read_csv(HERE / "crossover_fixture.csv"), "pecan", "aprel").drop(index=2)
    x = np.column_stack([np.ones(len(d)), d["method_c"], d["period_c"], d["method_c"] * d["period_c"]])
    fit = fit_random_intercept(d["value"].to_numpy(), x, d["participant"].to_numpy(), 1.0)
    assert fit.theta == pytest.approx(1.05833522827, abs=1e-5)
    assert fit.sigma == pytest.approx(0.731916813242, abs=1e-6)
    assert fit.reml_criterion == pytest.approx(60.3770396088, abs=1e-6)
    assert fit.beta == pytest.approx([4.263206053431, -1.219745440196, 0.629921226471,
                                      1.826824213725], abs=1e-6)
    assert fit.se == pytest.approx([0.272082254082, 0.310010321079, 0.310010321079,
                                    1.088329016328], abs=1e-6)
    assert fit.df == pytest.approx([10.20471033362, 9.64171666695, 9.64171666693,
                                    10.20471033378], abs=1e-4)
    from analysis.crossover import _effect

    lower = [3.6586134276778, -1.9139865891532, -0.0643199224867, -0.5915462892838]
    upper = [4.867798679185, -0.525504291238, 1.324162375429, 4.245194716733]
    pvals = [1.80431027287e-08, 3.00383843612e-03, 7.06240639280e-02, 1.23552172924e-01]
    for k in range(4):
        e = _effect(str(k), fit.beta[k], fit.se[k], fit.df[k])
        assert (e.ci_low, e.ci_high) == pytest.approx((lower[k], upper[k]), abs=1e-4)
        assert e.p == pytest.approx(pvals[k], abs=1e-4, rel=1e-4)


def test_attempts_gee_matches_geepack() -> None:
    # R: t <- read.csv("crossover_attempts_fixture.csv"); effect coding as above;
    #    t <- t[order(t$participant, t$period), ]
    #    summary(geepack::geeglm(attempts ~ method_c + period_c, id = factor(participant), data = t,
    #                            family = poisson, corstr = "exchangeable"))$coefficients
    #                 Estimate        Std.err
    #    method_c    -0.48673269850 0.1081641762   (Pr(>|W|) 6.797147714e-06)
    #    period_c    -0.02430955623 0.1221864387
    t = pd.read_csv(HERE / "crossover_attempts_fixture.csv")
    r = attempts_gee(t, "pecan", "aprel", cap="10 attempts")
    assert r.ok and (r.n_participants, r.n_targets, r.at_cap) == (12, 96, 2)
    assert r.method.estimate == pytest.approx(-0.4867326985, abs=1e-4)
    assert r.method.se == pytest.approx(0.1081641762, abs=1e-4)
    assert r.method.p == pytest.approx(6.797147714e-06, rel=0.01)
    assert r.period.estimate == pytest.approx(-0.02430955623, abs=1e-4)
    assert r.period.se == pytest.approx(0.1221864387, abs=1e-4)


def test_models_refuse_degenerate_designs() -> None:
    d = pd.read_csv(HERE / "crossover_fixture.csv")
    few = d[d["participant"].isin(["P00", "P01", "P02"])]
    assert "fewer than 4 participants" in crossover_mixed_model(few, "pecan", "aprel").message
    same_order = d[d["participant"].isin([f"P{k:02d}" for k in range(0, 12, 2)])]
    msg = crossover_mixed_model(same_order, "pecan", "aprel").message
    assert "same order" in msg
    flat = d.assign(value=3.0)
    assert "constant" in crossover_mixed_model(flat, "pecan", "aprel").message
    t = pd.read_csv(HERE / "crossover_attempts_fixture.csv").assign(attempts=2)
    assert "constant" in attempts_gee(t, "pecan", "aprel").message


def test_mixed_model_on_the_boundary_matches_lmer_singular_fit() -> None:
    # pilot-like attempts (10 participants): lme4 reports "boundary (singular) fit", participant SD 0
    # R: summary(lmer(y ~ method_c * period_c + (1 | participant), d))$coefficients
    #    method_c -2.1250 0.4261015; period_c -1.0250 0.4261015; method_c:period_c 1.2500 0.8522030
    y = [4.0, 2.75, 4.75, 2.5, 4.0, 2.25, 5.0, 2.5, 2.25, 4.75,
         7.25, 2.25, 4.0, 1.5, 4.75, 2.0, 5.0, 2.5, 5.75, 2.5]  # fmt: skip
    participant = [k // 2 for k in range(20)]
    method = ["aprel", "pecan"] * 10
    period = [2, 1, 1, 2] * 5
    d = pd.DataFrame({"participant": participant, "method": method, "period": period, "value": y})
    r = crossover_mixed_model(d, "pecan", "aprel")
    # lmerTest: df 16.0000000001 for every effect (the OLS residual df at theta = 0);
    #    method_c p 1.34325462934e-04 CI [-3.028294856955, -1.221705143045];
    #    method_c:period_c p 1.61813676935e-01 CI [-0.556589713909, 3.056589713909]
    #    isSingular(m2) TRUE, getME(m2, "theta") 0
    assert r.ok and r.singular and r.participant_variance == 0.0
    assert r.method.df == pytest.approx(16.0, abs=1e-4)
    assert r.interaction.df == pytest.approx(16.0, abs=1e-4)
    assert r.method.p == pytest.approx(1.34325462934e-04, abs=1e-8)
    assert r.interaction.p == pytest.approx(1.61813676935e-01, abs=1e-6)
    assert (r.method.ci_low, r.method.ci_high) == pytest.approx((-3.028294857, -1.221705143), abs=1e-5)
    assert r.method.estimate == pytest.approx(-2.125, abs=1e-6)
    assert r.method.se == pytest.approx(0.426101513726, abs=1e-6)
    assert r.period.estimate == pytest.approx(-1.025, abs=1e-6)
    assert r.interaction.se == pytest.approx(0.852203027453, abs=1e-6)


def test_first_period_comparison_matches_welch_t_test() -> None:
    # R: p1 <- d[d$period == 1, ]; t.test(p1$value[p1$method == "pecan"],
    #                                      p1$value[p1$method == "aprel"])
    #    t = -4.28034516301046, df = 9.84276351764052, p = 0.00166969262226,
    #    CI [-3.03524556479629, -0.95408776853704], means 2.88166666666667 4.87633333333333
    d = pd.read_csv(HERE / "crossover_fixture.csv")
    r = first_period_comparison(d, "pecan", "aprel")
    assert r.ok and (r.n_first, r.n_second) == (6, 6)
    assert r.diff == pytest.approx(2.88166666666667 - 4.87633333333333, abs=1e-10)
    assert (r.t, r.df, r.p) == pytest.approx((-4.28034516301046, 9.84276351764052,
                                              0.00166969262226), abs=1e-9)
    assert (r.ci_low, r.ci_high) == pytest.approx((-3.03524556479629, -0.95408776853704), abs=1e-9)
    # both significant, same sign: no disagreement sentence
    assert carryover_agreement(crossover_mixed_model(d, "pecan", "aprel"), r) is None
    one = d[~((d["period"] == 1) & (d["method"] == "aprel"))].iloc[:-2]
    assert "fewer than 2 participants started with each method" in first_period_comparison(
        d[d["method"] == "pecan"], "pecan", "aprel").message
    assert first_period_comparison(one, "pecan", "aprel").n_second == 0
