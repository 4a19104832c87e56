"""The four statistics of the report, on top of scipy / pingouin / statsmodels, with pinned conventions.

Conventions (validated against R in tests/analysis/test_analysis_stats_vs_r.py):

- `paired_ttest(x, y)`: two-tailed, pairs with a missing value dropped (R's complete cases);
  `mean_diff = mean(x - y)`, the 95 % CI is of that mean difference, `cohen_dz = mean(d) / sd(d)`
  with d = x - y and sd with ddof = 1 (pingouin's paired Cohen's d is d_av, which differs).
- `one_way_anova(df, dv, between)`: classic (equal-variance) F test; `eta_sq = SS_between / SS_total`.
- `tukey_hsd(df, dv, between)`: every pair of groups (sorted), `diff = mean(group2) - mean(group1)`
  (R's `TukeyHSD` sign; pingouin's `pairwise_tukey` has the opposite sign), 95 % family-wise CI,
  `p_adj` from the studentized range distribution.
- `cronbach_alpha(items_df)`: rows = respondents, columns = items already reverse-scored; rows with
  a missing item dropped (listwise); 95 % CI by Feldt's method (pingouin, rounded to 3 decimals)
  with n = the complete respondents (pingouin alone would count the dropped rows too).

Degenerate input (fewer than 2 observations, constant differences, unequal pairs, no variance)
never produces a bare NaN: result objects carry `ok == False` and a `message` saying why (their
numbers are NaN then), and `tukey_hsd`, which returns a table, raises `ValueError` with the message.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pandas as pd

NAN = float("nan")


class Checked:
    """Mixin of the result types: `ok` is False when `message` says why there are no numbers."""

    message: str | None

    @property
    def ok(self) -> bool:
        """True when the numbers are a valid result (False: see `message`)."""
        return self.message is None


@dataclass(frozen=True)
class PairedTTest(Checked):
    """A two-tailed paired t-test of x against y (see the module docstring for conventions)."""

    t: float
    dof: int
    p: float
    mean_diff: float
    ci_low: float
    ci_high: float
    cohen_dz: float
    n: int
    message: str | None = None


@dataclass(frozen=True)
class Anova(Checked):
    """A one-way between-groups ANOVA."""

    f: float
    df_between: int
    df_within: int
    p: float
    eta_sq: float
    n: int
    message: str | None = None


@dataclass(frozen=True)
class CronbachAlpha(Checked):
    """Cronbach's alpha of k items over n complete respondents, with Feldt's 95 % CI."""

    alpha: float
    ci_low: float
    ci_high: float
    n: int
    k: int
    message: str | None = None


def _as_float_array(values: Sequence[float] | np.ndarray | pd.Series, name: str) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric: {exc}") from exc
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    return arr


def paired_ttest(x: Sequence[float], y: Sequence[float]) -> PairedTTest:
    """Two-tailed paired t-test of `x` vs `y` (same participants, same order)."""
    from scipy import stats

    a, b = _as_float_array(x, "x"), _as_float_array(y, "y")

    def bad(message: str, n: int) -> PairedTTest:
        return PairedTTest(NAN, max(n - 1, 0), NAN, NAN, NAN, NAN, NAN, n, message)

    if a.size != b.size:
        return bad(f"unequal pairs: x has {a.size} values, y has {b.size}", min(a.size, b.size))
    keep = np.isfinite(a) & np.isfinite(b)
    a, b = a[keep], b[keep]
    n = int(a.size)
    if n < 2:
        return bad(f"fewer than 2 complete pairs (n = {n})", n)
    d = a - b
    if np.ptp(d) == 0:
        return bad(f"the differences are constant (all {d[0]:g}): t is undefined", n)
    res = stats.ttest_rel(a, b)
    ci = res.confidence_interval(0.95)
    return PairedTTest(
        t=float(res.statistic),
        dof=int(res.df),
        p=float(res.pvalue),
        mean_diff=float(d.mean()),
        ci_low=float(ci.low),
        ci_high=float(ci.high),
        cohen_dz=float(d.mean() / d.std(ddof=1)),
        n=n,
    )


def _groups(df: pd.DataFrame, dv: str, between: str) -> pd.DataFrame:
    """The (dv, between) columns with missing values dropped; ValueError naming a bad column."""
    if not isinstance(df, pd.DataFrame):
        raise ValueError(f"expected a pandas DataFrame, got {type(df).__name__}")
    missing = [c for c in (dv, between) if c not in df.columns]
    if missing:
        raise ValueError(f"column(s) {missing} not in the data (columns: {list(df.columns)})")
    data = pd.DataFrame(
        {"value": pd.to_numeric(df[dv], errors="coerce"), "group": df[between].astype(str)}
    )
    data = data[np.isfinite(data["value"].to_numpy(dtype=float)) & df[between].notna().to_numpy()]
    return data.reset_index(drop=True)


def _group_problem(data: pd.DataFrame) -> str | None:
    """Why a between-groups test cannot be computed on `data`, or None."""
    k = data["group"].nunique()
    if k < 2:
        return f"fewer than 2 groups with data (groups: {sorted(data['group'].unique())})"
    if len(data) - k < 1:
        return f"too few observations ({len(data)} in {k} groups): no within-group degrees of freedom"
    spread = data.groupby("group")["value"].agg(lambda v: float(np.ptp(v.to_numpy())))
    if float(spread.max()) == 0.0:
        return "no variance within any group: F is undefined"
    return None


def one_way_anova(df: pd.DataFrame, dv: str = "value", between: str = "method") -> Anova:
    """One-way ANOVA of `dv` across the levels of `between` (long-format `df`)."""
    import pingouin as pg

    data = _groups(df, dv, between)
    n = len(data)
    problem = _group_problem(data)
    if problem:
        k = data["group"].nunique()
        return Anova(NAN, max(k - 1, 0), max(n - k, 0), NAN, NAN, n, problem)
    with warnings.catch_warnings():  # pingouin 0.7 uses a pandas API deprecated in pandas 3.1
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", FutureWarning)
        table = pg.anova(data=data, dv="value", between="group", detailed=True)
    ss_between, ss_within = float(table["SS"].iloc[0]), float(table["SS"].iloc[1])
    return Anova(
        f=float(table["F"].iloc[0]),
        df_between=int(table["DF"].iloc[0]),
        df_within=int(table["DF"].iloc[1]),
        p=float(table["p_unc"].iloc[0]),
        eta_sq=ss_between / (ss_between + ss_within),
        n=n,
    )


TUKEY_COLUMNS = ["group1", "group2", "diff", "ci_low", "ci_high", "p_adj"]


def tukey_hsd(df: pd.DataFrame, dv: str = "value", between: str = "method") -> pd.DataFrame:
    """Tukey HSD of every pair of groups; diff = mean(group2) - mean(group1) as in R."""
    from statsmodels.stats.multicomp import pairwise_tukeyhsd

    data = _groups(df, dv, between)
    problem = _group_problem(data)
    if problem:
        raise ValueError(f"Tukey HSD not computed: {problem}")
    res = pairwise_tukeyhsd(data["value"].to_numpy(), data["group"].to_numpy(), alpha=0.05)
    names = [str(g) for g in res.groupsunique]
    pairs = [(names[i], names[j]) for i in range(len(names)) for j in range(i + 1, len(names))]
    table = pd.DataFrame(
        {
            "group1": [p[0] for p in pairs],
            "group2": [p[1] for p in pairs],
            "diff": np.asarray(res.meandiffs, dtype=float),  # statsmodels: group2 - group1
            "ci_low": np.asarray(res.confint, dtype=float)[:, 0],
            "ci_high": np.asarray(res.confint, dtype=float)[:, 1],
            "p_adj": np.asarray(res.pvalues, dtype=float),
        }
    )
    return table[TUKEY_COLUMNS]


def cronbach_alpha(items_df: pd.DataFrame) -> CronbachAlpha:
    """Cronbach's alpha (rows = respondents, columns = reverse-scored items), listwise complete."""
    import pingouin as pg

    if not isinstance(items_df, pd.DataFrame):
        raise ValueError(f"expected a pandas DataFrame, got {type(items_df).__name__}")
    data = items_df.apply(pd.to_numeric, errors="coerce").astype(float).dropna(axis=0, how="any")
    n, k = data.shape

    def bad(message: str) -> CronbachAlpha:
        return CronbachAlpha(NAN, NAN, NAN, n, k, message)

    if k < 2:
        return bad(f"fewer than 2 items (k = {k})")
    if n < 2:
        return bad(f"fewer than 2 complete respondents (n = {n})")
    if float(data.sum(axis=1).var(ddof=1)) == 0.0:
        return bad("the total scores have no variance: alpha is undefined")
    alpha, ci = pg.cronbach_alpha(data=data, nan_policy="listwise")
    if not math.isfinite(float(alpha)):
        return bad("alpha is not finite for these data")
    return CronbachAlpha(float(alpha), float(ci[0]), float(ci[1]), n, k)
