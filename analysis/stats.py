"""The paired and reliability statistics of the report, on scipy / pingouin / statsmodels, with pinned conventions.

Conventions (validated against R in tests/analysis/test_analysis_stats_vs_r.py):

- `paired_ttest(x, y)`: two-tailed, pairs with a missing value dropped (R's complete cases);
  `mean_diff = mean(x - y)`, the 95 % CI is of that mean difference, `cohen_dz = mean(d) / sd(d)`
  with d = x - y and sd with ddof = 1 (pingouin's paired Cohen's d is d_av, which differs).
- `one_way_anova(df, dv, between)`: classic (equal-variance) F test; `eta_sq = SS_between / SS_total`.
- `tukey_hsd(df, dv, between)`: every pair of groups (sorted), `diff = mean(group2) - mean(group1)`
  (R's `TukeyHSD` sign; pingouin's `pairwise_tukey` has the opposite sign), 95 % family-wise CI,
  `p_adj` from the studentized range distribution.
- `cronbach_alpha(items_df)`: rows = respondents, columns = items already reverse-scored; rows with
  a missing item dropped (listwise); alpha from pingouin; 95 % CI by Feldt's method computed here,
  unrounded, as psych's `alpha.ci` (pingouin rounds its CI to 3 decimals), with n = the complete
  respondents.
- `wilcoxon_signed_rank(x, y)`: R's `wilcox.test(x, y, paired = TRUE)`: V = sum of the ranks of the
  positive differences x - y; zero differences dropped; exact p when fewer than 50 non-zero
  differences and no ties and no zeros, otherwise the normal approximation with tie correction and
  continuity correction.
- `shapiro_wilk(d)`: R's `shapiro.test` (3 to 5000 values, not all equal).
- `holm(pvalues)`: R's `p.adjust(p, "holm")`; missing p-values stay missing and do not count.
- `cohen_dz_ci(d)`: d_z = mean(d) / sd(d) with the 95 % CI from the noncentral t distribution
  (the CI of the noncentrality parameter of t = d_z sqrt(n), divided by sqrt(n)).

Missing values (NaN) are dropped; an infinite value is refused with a message naming its row
(it used to drop its pair silently). Degenerate input (fewer than 2 observations, constant
differences, unequal pairs, no variance) never produces a bare NaN: result objects carry `ok == False` and a `message` saying why (their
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


def infinite_problem(columns: dict[str, np.ndarray], labels: Sequence[object] | None = None
                     ) -> str | None:
    """A message naming the rows holding ±inf in any of `columns` (name → values), or None.

    NaN is a missing value (dropped, as R's complete cases); an infinite value is an upstream
    error that would otherwise drop its row silently, so it is refused. Rows are named by
    `labels` (e.g. "session 12") or by their 0-based position.
    """
    hits = []
    for name, values in columns.items():
        for i in np.flatnonzero(np.isinf(values)):
            where = str(labels[i]) if labels is not None else f"row {i}"
            hits.append(f"{where} ({name} = {values[i]:g})")
    if not hits:
        return None
    shown = ", ".join(hits[:8]) + (f" and {len(hits) - 8} more" if len(hits) > 8 else "")
    return f"non-finite value(s) refused: {shown}"


def paired_ttest(x: Sequence[float], y: Sequence[float],
                 labels: Sequence[object] | None = None) -> PairedTTest:
    """Two-tailed paired t-test of `x` vs `y` (same participants, same order); `labels` name the
    pairs in messages (an infinite value is refused naming its pair)."""
    from scipy import stats

    a, b = _as_float_array(x, "x"), _as_float_array(y, "y")

    def bad(message: str, n: int) -> PairedTTest:
        return PairedTTest(NAN, max(n - 1, 0), NAN, NAN, NAN, NAN, NAN, n, message)

    if a.size != b.size:
        return bad(f"unequal pairs: x has {a.size} values, y has {b.size}", min(a.size, b.size))
    infinite = infinite_problem({"x": a, "y": b}, labels)
    if infinite:
        return bad(infinite, int(a.size))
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
    data = items_df.apply(pd.to_numeric, errors="coerce").astype(float)
    infinite = infinite_problem({str(c): data[c].to_numpy() for c in data.columns},
                                [f"respondent {i}" for i in data.index])
    if infinite:
        return CronbachAlpha(NAN, NAN, NAN, len(data), data.shape[1], infinite)
    data = data.dropna(axis=0, how="any")
    n, k = data.shape

    def bad(message: str) -> CronbachAlpha:
        return CronbachAlpha(NAN, NAN, NAN, n, k, message)

    if k < 2:
        return bad(f"fewer than 2 items (k = {k})")
    if n < 2:
        return bad(f"fewer than 2 complete respondents (n = {n})")
    if float(data.sum(axis=1).var(ddof=1)) == 0.0:
        return bad("the total scores have no variance: alpha is undefined")
    if float(data.var(axis=0, ddof=1).min()) == 0.0:
        constant = [str(c) for c in data.columns if float(data[c].var(ddof=1)) == 0.0]
        return bad(f"constant item(s) {', '.join(constant)}: every respondent gave the same answer")
    alpha, _rounded_ci = pg.cronbach_alpha(data=data, nan_policy="listwise")
    if not math.isfinite(float(alpha)):
        return bad("alpha is not finite for these data")
    low, high = feldt_ci(float(alpha), n, k)
    return CronbachAlpha(float(alpha), low, high, n, k)


def feldt_ci(alpha: float, n: int, k: int, level: float = 0.95) -> tuple[float, float]:
    """Feldt's CI of Cronbach's alpha for n respondents and k items, as psych's `alpha.ci`:
    1 - (1 - alpha) F quantiles with (n - 1, (n - 1)(k - 1)) degrees of freedom, unrounded."""
    from scipy import stats

    df1, df2 = n - 1, (n - 1) * (k - 1)
    tail = (1.0 - level) / 2.0
    low = 1.0 - (1.0 - alpha) * float(stats.f.ppf(1.0 - tail, df1, df2))
    high = 1.0 - (1.0 - alpha) * float(stats.f.ppf(tail, df1, df2))
    return low, high


@dataclass(frozen=True)
class WilcoxonTest(Checked):
    """R's paired Wilcoxon signed-rank test of x against y (differences x - y).

    `statistic` is V, the sum of the ranks of the positive differences; `n` the complete pairs,
    `n_nonzero` the pairs left after dropping zero differences; `exact` says which p R reports.
    """

    statistic: float
    p: float
    n: int
    n_nonzero: int
    exact: bool
    ties: bool
    zeros: int
    message: str | None = None


def _complete_pairs(x: Sequence[float], y: Sequence[float], labels: Sequence[object] | None = None
                    ) -> tuple[np.ndarray, np.ndarray, str | None]:
    a, b = _as_float_array(x, "x"), _as_float_array(y, "y")
    if a.size != b.size:
        return a, b, f"unequal pairs: x has {a.size} values, y has {b.size}"
    infinite = infinite_problem({"x": a, "y": b}, labels)
    if infinite:
        return a, b, infinite
    keep = np.isfinite(a) & np.isfinite(b)
    return a[keep], b[keep], None


def wilcoxon_signed_rank(x: Sequence[float], y: Sequence[float],
                         labels: Sequence[object] | None = None) -> WilcoxonTest:
    """Two-sided paired Wilcoxon signed-rank test of `x` vs `y`, as R's `wilcox.test(paired=TRUE)`
    (`labels` name the pairs in messages)."""
    from scipy import stats

    a, b, problem = _complete_pairs(x, y, labels)
    n = int(min(a.size, b.size))

    def bad(message: str, nonzero: int = 0, zeros: int = 0) -> WilcoxonTest:
        return WilcoxonTest(NAN, NAN, n, nonzero, False, False, zeros, message)

    if problem:
        return bad(problem)
    if n < 2:
        return bad(f"fewer than 2 complete pairs (n = {n})")
    d = a - b
    zeros = int(np.sum(d == 0))
    d = d[d != 0]
    m = int(d.size)
    if m == 0:
        return bad(f"all {n} differences are zero: no signed ranks", 0, zeros)
    ranks = stats.rankdata(np.abs(d))
    v = float(ranks[d > 0].sum())
    ties = bool(np.unique(np.abs(d)).size < m)
    exact = m < 50 and not ties and zeros == 0
    if exact:
        # scipy's exact null distribution of the signed-rank statistic (R's psignrank)
        res = stats.wilcoxon(d, zero_method="wilcox", method="exact", alternative="two-sided")
        p = float(res.pvalue)
    else:
        # R: z = (V - n(n+1)/4 - 0.5 sign) / sigma with the tie-corrected variance
        _, counts = np.unique(ranks, return_counts=True)
        sigma = math.sqrt(m * (m + 1) * (2 * m + 1) / 24 - float(np.sum(counts**3 - counts)) / 48)
        z = v - m * (m + 1) / 4
        z = (z - math.copysign(0.5, z) if z != 0 else 0.0) / sigma
        p = float(2 * min(stats.norm.cdf(z), stats.norm.sf(z)))
    return WilcoxonTest(v, min(1.0, p), n, m, exact, ties, zeros)


@dataclass(frozen=True)
class ShapiroWilk(Checked):
    """Shapiro-Wilk test of normality (R's `shapiro.test`)."""

    w: float
    p: float
    n: int
    message: str | None = None


def shapiro_wilk(d: Sequence[float], labels: Sequence[object] | None = None) -> ShapiroWilk:
    """Shapiro-Wilk W and p of the non-missing values of `d` (3 to 5000 values, not all equal;
    an infinite value is refused naming its row)."""
    from scipy import stats

    v = _as_float_array(d, "d")
    infinite = infinite_problem({"d": v}, labels)
    if infinite:
        return ShapiroWilk(NAN, NAN, int(v.size), infinite)
    v = v[np.isfinite(v)]
    n = int(v.size)
    if n < 3:
        return ShapiroWilk(NAN, NAN, n, f"fewer than 3 values (n = {n}): normality not testable")
    if n > 5000:
        return ShapiroWilk(NAN, NAN, n, f"more than 5000 values (n = {n}), as R's shapiro.test")
    if np.ptp(v) == 0:
        return ShapiroWilk(NAN, NAN, n, f"all values are equal ({v[0]:g}): normality not testable")
    res = stats.shapiro(v)
    return ShapiroWilk(float(res.statistic), float(res.pvalue), n)


def holm(pvalues: Sequence[float]) -> np.ndarray:
    """Holm-adjusted p-values, as R's `p.adjust(p, "holm")`; NaN in, NaN out (not counted)."""
    from statsmodels.stats.multitest import multipletests

    p = _as_float_array(pvalues, "pvalues")
    if np.any((p[np.isfinite(p)] < 0) | (p[np.isfinite(p)] > 1)):
        raise ValueError("p-values must lie in [0, 1]")
    out = np.full(p.shape, NAN)
    finite = np.isfinite(p)
    if finite.any():
        out[finite] = multipletests(p[finite], alpha=0.05, method="holm")[1]
    return out


@dataclass(frozen=True)
class EffectSizeCI(Checked):
    """Cohen's d_z = mean(d) / sd(d) with a noncentral-t confidence interval."""

    dz: float
    ci_low: float
    ci_high: float
    n: int
    level: float = 0.95
    message: str | None = None


def cohen_dz_ci(d: Sequence[float], level: float = 0.95,
                labels: Sequence[object] | None = None) -> EffectSizeCI:
    """d_z of the paired differences `d` (missing values dropped, infinite ones refused) and its
    noncentral-t CI."""
    from scipy import optimize, stats

    v = _as_float_array(d, "d")
    infinite = infinite_problem({"d": v}, labels)
    if infinite:
        return EffectSizeCI(NAN, NAN, NAN, int(v.size), level, infinite)
    v = v[np.isfinite(v)]
    n = int(v.size)
    if n < 2:
        return EffectSizeCI(NAN, NAN, NAN, n, level, f"fewer than 2 complete pairs (n = {n})")
    sd = float(v.std(ddof=1))
    if sd == 0.0:
        return EffectSizeCI(NAN, NAN, NAN, n, level,
                            f"the differences are constant (all {v[0]:g}): d_z is undefined")
    dz = float(v.mean()) / sd
    t, df = dz * math.sqrt(n), n - 1
    tail = (1.0 - level) / 2.0

    def cdf(ncp: float) -> float:
        # scipy's nct.cdf returns NaN far in a tail (|t| large, e.g. t = -15 with 19 df); there the
        # probability is ~0 (ncp well above t) or ~1 (ncp well below t)
        p = float(stats.nct.cdf(t, df, ncp))
        return p if math.isfinite(p) else (0.0 if ncp > t else 1.0)

    def root(target: float) -> float:
        f = lambda ncp: cdf(ncp) - target  # noqa: E731
        lo, hi = t - 10.0, t + 10.0
        while f(lo) < 0:
            lo -= 10.0
        while f(hi) > 0:
            hi += 10.0
        return float(optimize.brentq(f, lo, hi, xtol=1e-12))

    with warnings.catch_warnings():  # scipy's nct may warn about precision far in the tails
        warnings.simplefilter("ignore", RuntimeWarning)
        low, high = root(1.0 - tail), root(tail)
    return EffectSizeCI(dz, low / math.sqrt(n), high / math.sqrt(n), n, level)
