"""Attempts and success as counts and binary outcomes against R 4.2.2 (MASS 7.3-58.2,
sandwich 3.0-2, geepack 1.3.9, brglm2 0.9).

R set-up for every test (the fixture of tests/analysis/test_analysis_crossover_vs_r.py):
    t <- read.csv("crossover_attempts_fixture.csv")
    t$method_c <- ifelse(t$method == "pecan", .5, -.5); t$period_c <- ifelse(t$period == 1, -.5, .5)
    t <- t[order(t$participant, t$period), ]
    # a cap of 4 attempts: a target that needed more is censored at 4 (15 of 96)
    t4 <- t; t4$success <- as.integer(t$attempts <= 4); t4$attempts <- pmin(t$attempts, 4)
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from analysis.counts import (
    attempts_negbin,
    attempts_survival,
    censored_worst_rank,
    person_periods,
    poisson_dispersion,
    success_gee,
)
from analysis.crossover import effect_coded

HERE = Path(__file__).parent


@pytest.fixture
def targets() -> pd.DataFrame:
    return pd.read_csv(HERE / "crossover_attempts_fixture.csv")


@pytest.fixture
def capped(targets) -> pd.DataFrame:
    return targets.assign(success=(targets["attempts"] <= 4).astype(float),
                          attempts=targets["attempts"].clip(upper=4))


def test_pearson_dispersion_matches_glm(targets) -> None:
    # R: g <- glm(attempts ~ method_c + period_c, poisson, t)
    #    sum(residuals(g, "pearson")^2) / df.residual(g)   1.33350709966
    assert poisson_dispersion(targets, "pecan", "aprel") == pytest.approx(1.33350709966, abs=1e-9)


def test_negative_binomial_matches_glm_nb_with_vcovcl(targets) -> None:
    # R: m <- MASS::glm.nb(attempts ~ method_c + period_c, t); coef(m); m$theta
    #    method_c -0.4868610840366  period_c -0.0271460327753  theta 10.3118385556
    #    sqrt(diag(sandwich::vcovCL(m, cluster = ~participant)))
    #    method_c 0.112886917782  period_c 0.135539218603
    r = attempts_negbin(targets, "pecan", "aprel")
    assert r.ok and (r.n_participants, r.n_rows) == (12, 96)
    assert r.extra == pytest.approx(10.3118385556, rel=1e-5)
    assert r.method.estimate == pytest.approx(-0.4868610840366, abs=1e-6)
    assert r.period.estimate == pytest.approx(-0.0271460327753, abs=1e-6)
    assert r.method.se == pytest.approx(0.112886917782, abs=1e-6)
    assert r.period.se == pytest.approx(0.135539218603, abs=1e-6)


def test_discrete_time_survival_matches_geeglm(capped) -> None:
    # R: pp <- one row per target and attempt k = 1..attempts, event = (k == attempts) & success
    #    nrow(pp) 227, sum(pp$event) 81
    #    s <- geeglm(event ~ log(k) + method_c + period_c, id = factor(participant), data = pp,
    #                family = binomial, corstr = "independence"); coef(summary(s))
    #    method_c 0.8992599609317 (Std.err 0.262828180573, p 0.000622825275449)
    #    period_c 0.0286288542311 (Std.err 0.252662104053)
    pp = person_periods(effect_coded(capped, "pecan", "aprel"))
    assert (len(pp), int(pp["event"].sum())) == (227, 81)
    r = attempts_survival(capped, "pecan", "aprel")
    assert r.ok and (r.n_rows, r.extra) == (227, 81)
    assert r.method.estimate == pytest.approx(0.8992599609317, abs=1e-8)
    assert r.method.se == pytest.approx(0.262828180573, abs=1e-8)
    assert r.method.p == pytest.approx(0.000622825275449, rel=1e-6)
    assert r.period.estimate == pytest.approx(0.0286288542311, abs=1e-8)
    assert r.period.se == pytest.approx(0.252662104053, abs=1e-8)


def test_success_binomial_gee_matches_geeglm(capped) -> None:
    # R: b <- geeglm(success ~ method_c + period_c, id = factor(participant), data = t4,
    #                family = binomial, corstr = "exchangeable"); coef(summary(b))
    #    method_c 1.621519587466 (Std.err 0.620224902282, p 0.008938280210321)
    #    period_c 0.232716887877 (Std.err 0.583304213155); alpha 0.2640338
    r = success_gee(capped, "pecan", "aprel")
    assert r.ok and r.n_rows == 96
    assert r.method.estimate == pytest.approx(1.621519587466, abs=1e-5)
    assert r.method.se == pytest.approx(0.620224902282, abs=1e-5)
    assert r.method.p == pytest.approx(0.008938280210321, abs=1e-5)
    assert r.period.estimate == pytest.approx(0.232716887877, abs=1e-5)
    assert r.period.se == pytest.approx(0.583304213155, abs=1e-5)


def test_degenerate_outcomes_are_named(targets, capped) -> None:
    every = targets.assign(success=1.0)
    assert "every target of aprel succeeded" in success_gee(every, "pecan", "aprel").message
    one = capped.assign(attempts=1, success=1.0)
    assert attempts_survival(one, "pecan", "aprel").message == "no attempt failed"
    flat = targets.assign(attempts=3)
    assert "constant" in attempts_negbin(flat, "pecan", "aprel").message
    bad = capped.assign(attempts=capped["attempts"].where(capped.index != 0, -2))
    assert "non-negative integers" in attempts_survival(bad, "pecan", "aprel").message


def test_worst_rank_censoring_matches_wilcox_test(targets) -> None:
    # R: s <- ifelse(t$attempts > 4, 5, t$attempts)      # censored at the cap of 4: scored 5
    #    m <- tapply(s, list(t$participant, t$method), mean)
    #    wilcox.test(m[, "pecan"], m[, "aprel"], paired = TRUE)   V = 3.5, p-value = 0.0163940986269
    t4 = targets.assign(at_cap=targets["attempts"] > 4, attempts=targets["attempts"].clip(upper=4),
                        attempt_limit=4)
    r = censored_worst_rank(t4, "pecan", "aprel")
    assert r.ok and r.n_censored == 15
    assert r.test.statistic == 3.5 and r.test.p == pytest.approx(0.0163940986269, abs=1e-10)
    unknown = t4.assign(attempt_limit=float("nan"))
    assert "attempt limit is unknown" in censored_worst_rank(unknown, "pecan", "aprel").message


@pytest.fixture
def separated(capped) -> pd.DataFrame:
    """Every pecan target succeeded at its first attempt (complete separation, as in a pilot)."""
    pecan = capped["method"] == "pecan"
    return capped.assign(attempts=capped["attempts"].where(~pecan, 1),
                         success=capped["success"].where(~pecan, 1.0))


def test_separation_falls_back_to_firth_as_brglm2(separated) -> None:
    # R (brglm2 0.9): sep <- t4; sep$attempts[sep$method == "pecan"] <- 1
    #    sep$success[sep$method == "pecan"] <- 1
    #    f <- glm(success ~ method_c + period_c, binomial, sep, method = "brglmFit",
    #             type = "AS_mean"); coef(summary(f))
    #    method_c 3.476996250278 (Std. Error 1.4393307989053, p 0.0157048499034950)
    #    period_c 2.47e-17 (Std. Error 0.6408825527338)
    r = success_gee(separated, "pecan", "aprel")
    assert r.ok and "every target of pecan succeeded (48 of 48; aprel 36 of 48)" in r.note
    assert r.method.estimate == pytest.approx(3.476996250278, abs=1e-6)
    assert r.method.se == pytest.approx(1.4393307989053, abs=1e-6)
    assert r.method.p == pytest.approx(0.0157048499034950, abs=1e-7)
    assert r.period.estimate == pytest.approx(0.0, abs=1e-6)
    assert r.period.se == pytest.approx(0.6408825527338, abs=1e-6)
    #    pp as above on sep: nrow 179, 84 events
    #    s <- glm(event ~ log(k) + method_c + period_c, binomial, pp, method = "brglmFit",
    #             type = "AS_mean"); coef(summary(s))
    #    method_c 5.7547037187852 (Std. Error 1.4593496335386, p 8.035646048255e-05)
    #    period_c 0.2071053609021 (Std. Error 0.3883443139881)
    s = attempts_survival(separated, "pecan", "aprel")
    assert s.ok and (s.n_rows, s.extra) == (179, 84) and "first attempt (48 of 48)" in s.note
    assert s.method.estimate == pytest.approx(5.7547037187852, abs=1e-6)
    assert s.method.se == pytest.approx(1.4593496335386, abs=1e-6)
    assert s.method.p == pytest.approx(8.035646048255e-05, rel=1e-5)
    assert s.period.estimate == pytest.approx(0.2071053609021, abs=1e-6)
    assert s.period.se == pytest.approx(0.3883443139881, abs=1e-6)


def test_firth_refuses_nothing_to_model(targets) -> None:
    every = targets.assign(success=1.0)
    r = success_gee(every, "pecan", "aprel")
    assert not r.ok and r.note is None and "complete separation" in r.message


def test_report_names_the_primary_test_and_the_firth_fallback(separated) -> None:
    from types import SimpleNamespace

    from analysis.document import Document, to_markdown
    from analysis.study_section import _count_model

    rows = separated.rename(columns={"participant": "session_id"}).assign(
        attempt_limit=4, at_cap=lambda d: d["success"] < 0.5)
    doc = Document("t")
    _count_model(doc, SimpleNamespace(targets=rows), ["pecan", "aprel"])
    md = to_markdown(doc)
    assert "the primary analysis of every measure is its declared paired test" in md
    assert "12 of 96 targets ended at the cap" in md
    assert "Pearson χ² / df of the Poisson GLM = " in md
    # the separated fixture's Firth estimates as brglm2 gives them: exp(3.476996) = 32.36
    assert "| Binomial GEE of success: Firth's bias-reduced logistic regression instead" in md
    assert "| method (pecan / aprel) | 32.36 [" in md and "| 0.016 |" in md
    assert "Discrete-time survival: Firth's" in md and "84 successes in 179 attempts" in md
