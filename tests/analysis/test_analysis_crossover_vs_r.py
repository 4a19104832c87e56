"""The crossover mixed model and the attempts GEE against R (lme4 1.1-31, geepack 1.3.9)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from analysis.crossover import attempts_gee, crossover_mixed_model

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
    assert r.method.p < 0.001 and r.method.ci_low < r.method.estimate < r.method.ci_high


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
    assert r.ok and r.singular
    assert r.method.estimate == pytest.approx(-2.125, abs=1e-6)
    assert r.method.se == pytest.approx(0.4261015, abs=2e-4)
    assert r.period.estimate == pytest.approx(-1.025, abs=1e-6)
    assert r.interaction.se == pytest.approx(0.8522030, abs=4e-4)
