"""Attempts and success modelled as what they are: counts with a cap, and binary outcomes.

Sensitivity analyses beside the primary paired tests (and the Poisson GEE of `analysis.crossover`),
on the per-target rows of a two-method crossover (participant, method, period, attempts, status /
success, at_cap), all with the effect coding of `analysis.crossover` (method = first − second,
period = 2 − 1), all clustered by participant:

- `poisson_dispersion`: Pearson χ² / residual df of the Poisson GLM `attempts ~ method_c +
  period_c` (R: `sum(residuals(glm(..., poisson), "pearson")^2) / df.residual`): above 1 the
  counts are overdispersed (the quasi-Poisson scale).
- `attempts_negbin`: negative binomial (NB2) GLM, θ by maximum likelihood (R: `MASS::glm.nb`),
  then cluster-robust (sandwich) SEs by participant (R: `sandwich::vcovCL(m, ~ participant)`,
  its default HC0 with the G / (G − 1) adjustment).
- `attempts_survival`: discrete-time survival ("succeeded at attempt k" given not before), one row
  per target and attempt, logit hazard `event ~ log(k) + method_c + period_c`, a target that
  ended at the cap without success right-censored at its last attempt; independence GEE with
  robust SE (R: `geepack::geeglm(..., family = binomial, corstr = "independence")`). The method
  odds ratio > 1 means the first method reaches a target in fewer attempts.
- `success_gee`: binomial GEE of per-target success, logit link, exchangeable within participant
  (R: `geeglm(success ~ method_c + period_c, family = binomial, corstr = "exchangeable")`; the
  working correlation's moment estimate with geepack's divisor, statsmodels `ddof_scale=0`).
- Under complete separation (every target of a method succeeded, or failed; every first attempt
  of a method succeeded) the logit GEEs have no finite estimate. The survival and success models
  then fall back to Firth's bias-reduced logistic regression (`firth_logit`; R: `glm(...,
  method = brglm2::brglmFit, type = "AS_mean")`), finite under separation, with Wald SEs from
  the Fisher information at the estimate; it treats targets as independent (no clustering by
  participant), which the report states.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis.crossover import Effect, _effect, _period_problem, count_problem, effect_coded
from analysis.stats import NAN, Checked, WilcoxonTest, wilcoxon_signed_rank


@dataclass(frozen=True)
class TargetModel(Checked):
    """A per-target model's method and period effects on the link scale (exp = ratio)."""

    model: str
    method: Effect | None
    period: Effect | None
    n_participants: int
    n_rows: int
    extra: float = NAN  # negative binomial: θ; survival: events (successes)
    message: str | None = None
    note: str | None = None  # why a fallback model replaced the planned one (separation)


def _prepared(targets: pd.DataFrame, first: str, second: str, column: str
              ) -> tuple[pd.DataFrame, str | None]:
    rows = effect_coded(targets, first, second)
    problem = count_problem(rows, column) if column == "attempts" else None
    rows = rows[np.isfinite(pd.to_numeric(rows[column], errors="coerce").astype(float))].copy()
    rows[column] = rows[column].astype(float)
    rows = rows.sort_values(["participant", "period"], kind="stable").reset_index(drop=True)
    if problem is None and rows["participant"].nunique() < 4:
        problem = f"fewer than 4 participants (n = {rows['participant'].nunique()})"
    if problem is None:
        problem = _period_problem(rows)
    return rows, problem


def _effects(params: pd.Series, bse: pd.Series) -> tuple[Effect, Effect] | None:
    if not np.all(np.isfinite(bse.to_numpy(dtype=float))):
        return None
    return (_effect("method", params["method_c"], bse["method_c"]),
            _effect("period", params["period_c"], bse["period_c"]))


def poisson_dispersion(targets: pd.DataFrame, first: str, second: str) -> float:
    """Pearson χ² / residual df of the Poisson GLM of attempts (NaN when not computable)."""
    import statsmodels.api as sm
    import statsmodels.formula.api as smf

    rows, problem = _prepared(targets, first, second, "attempts")
    if problem or len(rows) <= 3:
        return NAN
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = smf.glm("attempts ~ method_c + period_c", rows, family=sm.families.Poisson()).fit()
    return float(fit.pearson_chi2 / fit.df_resid)


def attempts_negbin(targets: pd.DataFrame, first: str, second: str) -> TargetModel:
    """NB2 GLM of attempts with θ by ML and participant-clustered sandwich SEs (see module doc)."""
    import statsmodels.api as sm
    import statsmodels.formula.api as smf

    rows, problem = _prepared(targets, first, second, "attempts")
    n_p, n = int(rows["participant"].nunique()), len(rows)

    def bad(message: str) -> TargetModel:
        return TargetModel("negative binomial", None, None, n_p, n, NAN, message)

    if problem:
        return bad(problem)
    if float(rows["attempts"].std(ddof=1)) == 0.0:
        return bad("the attempt counts are constant: no variance to model")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ml = smf.negativebinomial("attempts ~ method_c + period_c", rows).fit(
                disp=0, maxiter=500)
            alpha = float(ml.params["alpha"])
            if not (math.isfinite(alpha) and alpha > 1e-8):
                return bad("no overdispersion to model (θ → ∞): the Poisson model applies")
            fit = smf.glm("attempts ~ method_c + period_c", rows,
                          family=sm.families.NegativeBinomial(alpha=alpha)).fit()
        bse = pd.Series(np.sqrt(np.diag(_cluster_sandwich(fit, alpha, rows["participant"]))),
                        index=fit.params.index)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return bad(f"the negative binomial model could not be fitted: {exc}")
    effects = _effects(fit.params, bse)
    if effects is None:
        return bad("the negative binomial model's standard errors are not finite")
    return TargetModel("negative binomial", *effects, n_p, n, 1.0 / alpha)


def _cluster_sandwich(fit, alpha: float, clusters: pd.Series) -> np.ndarray:  # noqa: ANN001
    """Cluster-robust covariance of an NB2 log-link GLM, as R's `sandwich::vcovCL(m, cluster)`
    default (HC0 with the G / (G − 1) cluster adjustment): bread = the expected information's
    inverse, meat = the sum over clusters of the outer products of the summed scores."""
    x = np.asarray(fit.model.exog, float)
    y = np.asarray(fit.model.endog, float)
    mu = np.asarray(fit.mu, float)
    bread = np.linalg.inv(x.T @ (x * (mu / (1.0 + alpha * mu))[:, None]))
    scores = x * ((y - mu) / (1.0 + alpha * mu))[:, None]
    summed = pd.DataFrame(scores).groupby(pd.factorize(clusters)[0]).sum().to_numpy()
    g = summed.shape[0]
    return g / (g - 1.0) * bread @ (summed.T @ summed) @ bread


def person_periods(rows: pd.DataFrame) -> pd.DataFrame:
    """One row per target and real attempt k = 1..attempts: `event` = 1 at the attempt that
    succeeded, else 0 (a target without success is censored after its last attempt)."""
    succeeded = rows["success"].astype(float).to_numpy() > 0.5
    counts = rows["attempts"].astype(int).to_numpy()
    index = np.repeat(np.arange(len(rows)), counts)
    out = rows.iloc[index][["participant", "method_c", "period_c"]].reset_index(drop=True)
    k = np.concatenate([np.arange(1, c + 1) for c in counts]) if counts.sum() else np.array([])
    out["k"] = k.astype(float)
    last = np.concatenate([np.arange(1, c + 1) == c for c in counts]) if counts.sum() else []
    out["event"] = (np.asarray(last, bool) & np.repeat(succeeded, counts)).astype(float)
    return out


def firth_logit(x: np.ndarray, y: np.ndarray, max_iter: int = 200, tol: float = 1e-10
                ) -> tuple[np.ndarray, np.ndarray]:
    """Firth's bias-reduced logistic regression: the coefficients that solve the modified score
    X'(y − π + h (1/2 − π)) = 0 (h = the hat values of the weighted fit) and their SEs from the
    inverse Fisher information X'WX at the estimate (R: brglm2's `AS_mean` for a logit link).
    Raises `ValueError` when the iteration does not converge."""
    beta = np.zeros(x.shape[1])
    for _ in range(max_iter):
        pi = 1.0 / (1.0 + np.exp(-(x @ beta)))
        w = pi * (1.0 - pi)
        info = x.T @ (x * w[:, None])
        inv = np.linalg.inv(info)
        h = np.einsum("ij,jk,ik->i", x, inv, x) * w
        step = inv @ (x.T @ (y - pi + h * (0.5 - pi)))
        largest = float(np.max(np.abs(step)))
        if largest > 5.0:  # damp the first steps on separated data
            step *= 5.0 / largest
        beta = beta + step
        if largest < tol:
            pi = 1.0 / (1.0 + np.exp(-(x @ beta)))
            info = x.T @ (x * (pi * (1.0 - pi))[:, None])
            return beta, np.sqrt(np.diag(np.linalg.inv(info)))
    raise ValueError("Firth's logistic regression did not converge")


def _firth_model(name: str, data: pd.DataFrame, outcome: str, columns: list[str], n_p: int,
                 extra: float, why: str) -> TargetModel:
    """Firth fallback for a separated logit model: method and period effects, `why` as note."""
    x = np.column_stack([np.ones(len(data))] + [data[c].to_numpy(float) for c in columns])
    try:
        beta, se = firth_logit(x, data[outcome].to_numpy(float))
    except (ValueError, np.linalg.LinAlgError) as exc:
        return TargetModel(name, None, None, n_p, len(data), extra, f"{why}; and {exc}")
    params = pd.Series(beta, index=["Intercept", *columns])
    bse = pd.Series(se, index=params.index)
    effects = _effects(params, bse)
    if effects is None:
        return TargetModel(name, None, None, n_p, len(data), extra,
                           f"{why}; and Firth's model's standard errors are not finite")
    return TargetModel(name, *effects, n_p, len(data), extra, note=why)


def attempts_survival(targets: pd.DataFrame, first: str, second: str) -> TargetModel:
    """Discrete-time survival model of attempts to success, censored at the cap (module doc)."""
    import statsmodels.api as sm
    import statsmodels.formula.api as smf

    rows, problem = _prepared(targets, first, second, "attempts")
    n_p = int(rows["participant"].nunique())
    if "success" not in rows:
        problem = problem or "no success column: which attempt succeeded is unknown"
    if problem:
        return TargetModel("discrete-time survival", None, None, n_p, 0, NAN, problem)
    pp = person_periods(rows)
    events = int(pp["event"].sum())

    def bad(message: str) -> TargetModel:
        return TargetModel("discrete-time survival", None, None, n_p, len(pp), events, message)

    if events == 0 or events == len(pp):
        return bad("no attempt failed" if events else "no target succeeded")
    for method in (first, second):
        part = rows[rows["method"] == method]
        hits = pp.loc[pp["method_c"] == (0.5 if method == first else -0.5), "event"]
        why = None
        if len(hits) and hits.all():
            why = (f"every target of {method} succeeded at its first attempt ({len(part)} of "
                   f"{len(part)}): complete separation, the GEE's odds ratio is not finite")
        elif len(hits) and not hits.any():
            why = (f"no target of {method} succeeded: complete separation, the GEE's odds ratio "
                   "is not finite")
        if why is not None:
            if pp["k"].nunique() < 2:
                return bad(why)
            return _firth_model("discrete-time survival", pp.assign(log_k=np.log(pp["k"])),
                                "event", ["log_k", "method_c", "period_c"], n_p, events, why)
    if pp["k"].nunique() < 2:
        return bad("every target ended at its first attempt: no hazard over attempts to model")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = smf.gee("event ~ np.log(k) + method_c + period_c", "participant", pp,
                          family=sm.families.Binomial(),
                          cov_struct=sm.cov_struct.Independence()).fit()
    except (ValueError, np.linalg.LinAlgError) as exc:
        return bad(f"the survival model could not be fitted: {exc}")
    effects = _effects(fit.params, fit.bse)
    if effects is None:
        return bad("the survival model's standard errors are not finite (quasi-separation?)")
    return TargetModel("discrete-time survival", *effects, n_p, len(pp), events)


def success_gee(targets: pd.DataFrame, first: str, second: str) -> TargetModel:
    """Binomial GEE of per-target success (exchangeable within participant; module doc)."""
    import statsmodels.api as sm
    import statsmodels.formula.api as smf

    rows, problem = _prepared(targets, first, second, "success")
    n_p, n = int(rows["participant"].nunique()), len(rows)

    def bad(message: str) -> TargetModel:
        return TargetModel("binomial GEE", None, None, n_p, n, NAN, message)

    if problem:
        return bad(problem)
    values = rows["success"].to_numpy(float)
    if not np.isin(values, (0.0, 1.0)).all():
        return bad("success must be 0 or 1 per target")
    counts = {m: (int(part["success"].sum()), len(part)) for m, part in rows.groupby("method")}
    for method, (hit, total) in counts.items():
        if hit in (0, total):
            state = "succeeded" if hit else "failed"
            others = "; ".join(f"{m} {h} of {n}" for m, (h, n) in counts.items() if m != method)
            why = (f"every target of {method} {state} ({total} of {total}; {others}): complete "
                   "separation, the GEE's odds ratio is not finite")
            if all(h in (0, n) for h, n in counts.values()) and len(
                    {h == 0 for h, _ in counts.values()}) == 1:
                return bad(why)  # every target succeeded (or failed): nothing to model
            return _firth_model("binomial GEE", rows, "success", ["method_c", "period_c"], n_p,
                                NAN, why)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = smf.gee("success ~ method_c + period_c", "participant", rows,
                          family=sm.families.Binomial(),
                          cov_struct=sm.cov_struct.Exchangeable()).fit(ddof_scale=0)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return bad(f"the binomial GEE could not be fitted: {exc}")
    effects = _effects(fit.params, fit.bse)
    if effects is None:
        return bad("the binomial GEE's standard errors are not finite (quasi-separation?)")
    return TargetModel("binomial GEE", *effects, n_p, n)


@dataclass(frozen=True)
class WorstRankResult(Checked):
    """Paired Wilcoxon of per-participant mean attempts, a censored target scored cap + 1."""

    test: WilcoxonTest | None
    n_censored: int
    message: str | None = None


def censored_worst_rank(targets: pd.DataFrame, first: str, second: str) -> WorstRankResult:
    """Attempts with the cap as censoring, by worst-rank scoring: a target that ended at its
    attempt limit without success (`at_cap`) is scored `attempt_limit` + 1 (it needed more than
    the limit allowed, so it ranks behind every target that succeeded), then the per-participant
    means are compared by the paired Wilcoxon signed-rank test (R: `wilcox.test(x, y,
    paired = TRUE)` on those means). Rank-based, so it stays computable under complete
    separation, where the survival and binomial models are not."""
    rows = effect_coded(targets, first, second)
    problem = count_problem(rows, "attempts")
    at_cap = rows["at_cap"].fillna(False).astype(bool).to_numpy() if "at_cap" in rows else (
        np.zeros(len(rows), bool))
    limit = pd.to_numeric(rows.get("attempt_limit", pd.Series(np.nan, index=rows.index)),
                          errors="coerce").astype(float).to_numpy()
    if problem is None and np.any(at_cap & ~np.isfinite(limit)):
        problem = "a target is at the cap but its attempt limit is unknown"
    if problem:
        return WorstRankResult(None, int(at_cap.sum()), problem)
    score = np.where(at_cap, limit + 1.0, rows["attempts"].astype(float).to_numpy())
    means = rows.assign(score=score).pivot_table(index="participant", columns="method",
                                                 values="score", aggfunc="mean")
    if first not in means or second not in means:
        return WorstRankResult(None, int(at_cap.sum()), "a method has no targets")
    pair = means[[first, second]].dropna()
    test = wilcoxon_signed_rank(pair[first].to_numpy(), pair[second].to_numpy(),
                                [f"participant {p}" for p in pair.index])
    return WorstRankResult(test, int(at_cap.sum()), None if test.ok else test.message)
