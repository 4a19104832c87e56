"""Models of the two-period crossover: a linear mixed model and a Poisson GEE of attempt counts.

Both use effect coding so that each main effect is averaged over the other factor:
`method_c` = +0.5 for the first method of the comparison, -0.5 for the second (the method effect is
first − second); `period_c` = -0.5 in period 1, +0.5 in period 2 (the period effect is
period 2 − period 1). Their product is the method × period interaction (in a two-sequence crossover
it is the sequence / carry-over contrast, estimated between participants).

- `crossover_mixed_model`: statsmodels `MixedLM`, REML, a random intercept per participant, the
  variance ratio then settled on the profiled REML criterion (`analysis.satterthwaite`), t tests
  and CIs on Satterthwaite df; validated against R's
  `lmerTest::lmer(value ~ method_c * period_c + (1 | participant))`.
- `attempts_gee`: statsmodels `GEE`, Poisson family with log link, exchangeable working correlation
  within participant, robust (sandwich) standard errors, on per-target attempt counts; validated
  against R's `geepack::geeglm(attempts ~ method_c + period_c, id = participant,
  family = poisson, corstr = "exchangeable")`. Counts at the attempt cap are right-censored: the
  model treats them as observed counts, so the number of targets at the cap is reported with it.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis.satterthwaite import fit_random_intercept
from analysis.stats import NAN, Checked, infinite_problem


@dataclass(frozen=True)
class Effect:
    """One fixed effect: estimate, standard error, test statistic, two-sided p and 95 % CI.

    `df` finite: `z` is a t statistic on `df` (Satterthwaite) degrees of freedom and p and the CI
    come from that t distribution; `df` infinite: a Wald z with normal p and CI.
    """

    name: str
    estimate: float
    se: float
    z: float
    p: float
    ci_low: float
    ci_high: float
    df: float = math.inf


@dataclass(frozen=True)
class MixedModelResult(Checked):
    """Method, period and method × period effects of the crossover mixed model."""

    method: Effect | None
    period: Effect | None
    interaction: Effect | None
    n_participants: int
    n_obs: int
    message: str | None = None
    participant_variance: float = NAN
    residual_variance: float = NAN
    singular: bool = False  # lme4's isSingular(): θ = σ_participant / σ below 1e-4


@dataclass(frozen=True)
class CountModelResult(Checked):
    """Poisson GEE of attempts per target: effects on the log scale (exp = rate ratio)."""

    method: Effect | None
    period: Effect | None
    n_participants: int
    n_targets: int
    at_cap: int
    cap: str
    message: str | None = None


def _effect(name: str, est: float, se: float, df: float = math.inf) -> Effect:
    """Wald z (df infinite) or t on `df` degrees of freedom, with its two-sided p and 95 % CI."""
    from scipy import stats

    z = est / se if se > 0 else NAN
    dist = stats.norm if math.isinf(df) else stats.t(df)
    p = float(2 * dist.sf(abs(z))) if math.isfinite(z) else NAN
    q = float(dist.ppf(0.975))
    return Effect(name, float(est), float(se), float(z), p, float(est - q * se),
                  float(est + q * se), float(df))


def effect_coded(data: pd.DataFrame, first: str, second: str) -> pd.DataFrame:
    """Rows of `first` and `second` with `method_c` (+.5 / -.5) and `period_c` (-.5 / +.5).

    `data` needs columns participant, method and period (1 or 2).
    """
    rows = data[data["method"].isin([first, second])].copy()
    rows["method_c"] = np.where(rows["method"] == first, 0.5, -0.5)
    periods = sorted(pd.unique(rows["period"]))
    rows["period_c"] = np.where(rows["period"] == (periods[0] if periods else 1), -0.5, 0.5)
    return rows


def _row_labels(rows: pd.DataFrame) -> list[str]:
    """'participant P03, period 2' per row, for messages naming bad rows."""
    return [f"participant {p}, period {int(k) if pd.notna(k) else k}"
            for p, k in zip(rows["participant"], rows["period"])]


def count_problem(rows: pd.DataFrame, column: str) -> str | None:
    """Why `rows[column]` are not counts (non-negative integers; NaN = missing), naming the rows."""
    values = pd.to_numeric(rows[column], errors="coerce").astype(float).to_numpy()
    labels = _row_labels(rows)
    infinite = infinite_problem({column: values}, labels)
    if infinite:
        return infinite
    finite = np.isfinite(values)
    bad = np.flatnonzero(finite & ((values < 0) | (values != np.round(values))))
    if bad.size == 0:
        return None
    shown = ", ".join(f"{labels[i]} ({column} = {values[i]:g})" for i in bad[:8])
    more = f" and {bad.size - 8} more" if bad.size > 8 else ""
    return f"{column} must be counts (non-negative integers): {shown}{more}"


def _period_problem(rows: pd.DataFrame) -> str | None:
    if rows["period"].nunique() != 2:
        return f"the data have {rows['period'].nunique()} period(s); a crossover needs 2"
    if rows.groupby("method")["period"].nunique().min() < 2:
        return "every participant used the methods in the same order: method and period confounded"
    return None


def crossover_mixed_model(
    data: pd.DataFrame, first: str, second: str, value: str = "value"
) -> MixedModelResult:
    """`value ~ method_c * period_c + (1 | participant)` by REML on participants with both methods."""
    import statsmodels.formula.api as smf

    rows = effect_coded(data, first, second)
    y = pd.to_numeric(rows[value], errors="coerce").astype(float)
    infinite = infinite_problem({value: y.to_numpy()}, _row_labels(rows))
    if infinite:
        return MixedModelResult(None, None, None, int(rows["participant"].nunique()), len(rows),
                                infinite)
    rows = rows[np.isfinite(y)]
    both = rows.groupby("participant")["method"].nunique()
    rows = rows[rows["participant"].isin(both[both == 2].index)].rename(columns={value: "y"})
    rows["y"] = rows["y"].astype(float)
    n_p, n = int(rows["participant"].nunique()), len(rows)

    def bad(message: str) -> MixedModelResult:
        return MixedModelResult(None, None, None, n_p, n, message)

    if n_p < 4:
        return bad(f"fewer than 4 participants with both methods (n = {n_p})")
    problem = _period_problem(rows)
    if problem:
        return bad(problem)
    if float(rows["y"].std(ddof=1)) == 0.0:
        return bad("the values are constant: no variance to model")
    fit, errors = None, []
    for optimizer in ("lbfgs", "nm", "powell"):  # nm/powell cope with a variance on the boundary
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # convergence/boundary warnings: checked below
                model = smf.mixedlm("y ~ method_c * period_c", rows, groups=rows["participant"])
                candidate = model.fit(reml=True, method=optimizer, maxiter=5000)
        except (ValueError, np.linalg.LinAlgError) as exc:
            errors.append(f"{optimizer}: {exc}")
            continue
        if candidate.converged:
            fit = candidate
            break
        errors.append(f"{optimizer}: did not converge")
    if fit is None:
        return bad(f"the mixed model could not be fitted ({'; '.join(errors)})")
    start = math.sqrt(max(float(np.asarray(fit.cov_re)[0, 0]), 0.0) / float(fit.scale))
    x = np.column_stack([np.ones(n), rows["method_c"], rows["period_c"],
                         rows["method_c"] * rows["period_c"]])
    try:
        ri = fit_random_intercept(rows["y"].to_numpy(float), x, rows["participant"].to_numpy(),
                                  start)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return bad(f"the REML criterion could not be evaluated: {exc}")
    se, df = ri.se, ri.df
    if not np.all(np.isfinite(se)):
        return bad("the mixed model's standard errors are not finite (singular fit)")
    effects = [_effect(name, ri.beta[k], se[k], df[k])
               for k, name in ((1, "method"), (2, "period"), (3, "method × period"))]
    return MixedModelResult(
        *effects, n_p, n, participant_variance=(ri.theta * ri.sigma) ** 2,
        residual_variance=ri.sigma**2, singular=ri.singular,
    )


def attempts_gee(
    targets: pd.DataFrame, first: str, second: str, cap: str = "no cap"
) -> CountModelResult:
    """Poisson GEE of per-target `attempts` on method_c + period_c, clustered by participant.

    `targets` has participant, method, period, attempts and `at_cap` (bool: the target ended at its
    attempt limit without success, i.e. a right-censored count).
    """
    import statsmodels.api as sm
    import statsmodels.formula.api as smf

    rows = effect_coded(targets, first, second)
    problem = count_problem(rows, "attempts")
    rows = rows[np.isfinite(pd.to_numeric(rows["attempts"], errors="coerce").astype(float))].copy()
    rows["attempts"] = rows["attempts"].astype(float)
    rows = rows.sort_values(["participant", "period"], kind="stable").reset_index(drop=True)
    n_p, n = int(rows["participant"].nunique()), len(rows)
    at_cap = int(rows["at_cap"].fillna(False).astype(bool).sum()) if "at_cap" in rows else 0

    def bad(message: str) -> CountModelResult:
        return CountModelResult(None, None, n_p, n, at_cap, cap, message)

    if problem:
        return bad(problem)

    if n_p < 4:
        return bad(f"fewer than 4 participants (n = {n_p})")
    problem = _period_problem(rows)
    if problem:
        return bad(problem)
    if float(rows["attempts"].std(ddof=1)) == 0.0:
        return bad("the attempt counts are constant: no variance to model")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = smf.gee(
                "attempts ~ method_c + period_c", "participant", rows,
                family=sm.families.Poisson(), cov_struct=sm.cov_struct.Exchangeable(),
            ).fit()
    except (ValueError, np.linalg.LinAlgError) as exc:
        return bad(f"the GEE could not be fitted: {exc}")
    params, bse = fit.params, fit.bse
    if not np.all(np.isfinite(bse.to_numpy(dtype=float))):
        return bad("the GEE's standard errors are not finite")
    return CountModelResult(
        _effect("method", params["method_c"], bse["method_c"]),
        _effect("period", params["period_c"], bse["period_c"]),
        n_p, n, at_cap, cap,
    )


@dataclass(frozen=True)
class FirstPeriodResult(Checked):
    """Between-participant comparison of the first period only (Welch t): free of carry-over."""

    diff: float  # mean(first method) − mean(second method), period-1 values
    ci_low: float
    ci_high: float
    t: float
    df: float  # Welch-Satterthwaite
    p: float
    n_first: int  # participants who used the first method in period 1
    n_second: int
    message: str | None = None


def first_period_comparison(
    data: pd.DataFrame, first: str, second: str, value: str = "value"
) -> FirstPeriodResult:
    """Welch two-sample t-test of the period-1 values of `first` vs `second` (R's
    `t.test(x, y)`), the carry-over-free sensitivity analysis of a two-period crossover.

    `data` has participant, method, period and `value`; a participant counts once (their first
    period), whether or not they completed the second.
    """
    from scipy import stats

    rows = effect_coded(data, first, second)
    y = pd.to_numeric(rows[value], errors="coerce").astype(float)
    infinite = infinite_problem({value: y.to_numpy()}, _row_labels(rows))
    early = rows.assign(y=y)[(rows["period_c"] < 0) & np.isfinite(y)]
    a = early.loc[early["method"] == first, "y"].to_numpy(float)
    b = early.loc[early["method"] == second, "y"].to_numpy(float)

    def bad(message: str) -> FirstPeriodResult:
        return FirstPeriodResult(NAN, NAN, NAN, NAN, NAN, NAN, int(a.size), int(b.size), message)

    if infinite:
        return bad(infinite)
    if rows["period"].nunique() != 2:
        return bad(f"the data have {rows['period'].nunique()} period(s); a crossover needs 2")
    if a.size < 2 or b.size < 2:
        return bad(f"fewer than 2 participants started with each method ({first}: {a.size}, "
                   f"{second}: {b.size})")
    if float(np.var(a)) == 0.0 and float(np.var(b)) == 0.0:
        return bad("the first-period values have no variance within either method")
    res = stats.ttest_ind(a, b, equal_var=False)
    ci = res.confidence_interval(0.95)
    return FirstPeriodResult(float(a.mean() - b.mean()), float(ci.low), float(ci.high),
                             float(res.statistic), float(res.df), float(res.pvalue),
                             int(a.size), int(b.size))


def carryover_agreement(model: MixedModelResult, early: FirstPeriodResult,
                        alpha: float = 0.05) -> str | None:
    """A sentence when the crossover's method effect and the first-period comparison disagree (one
    significant at `alpha` and the other not, or opposite signs), else None."""
    if not (model.ok and early.ok and model.method is not None):
        return None
    m_sig, e_sig = model.method.p < alpha, early.p < alpha
    opposite = model.method.estimate * early.diff < 0
    if m_sig == e_sig and not opposite:
        return None
    what = "point in opposite directions" if opposite else (
        "significant in the crossover only" if m_sig else "significant in the first period only")
    seq = model.interaction
    carry = (f"the method × period (sequence) term has p = {seq.p:.3f}, so carry-over may bias the "
             "crossover estimate" if seq is not None and seq.p < alpha else
             "the method × period (sequence) term is not significant, but its between-participant "
             "test has little power")
    return (f"The crossover method effect and the first-period comparison disagree ({what}): "
            f"{carry}; the first-period comparison is free of carry-over but uses half the data "
            "and between-participant variance.")
