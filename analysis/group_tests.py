"""Tests across k groups for the benchmark: variance check, robust and rank-based omnibus tests,
their pairwise follow-ups, and the blocked (paired-by-seed) tests.

Conventions (validated against R 4.2.2 in tests/analysis/test_analysis_group_tests_vs_r.py):

- `levene_test`: Brown-Forsythe (deviations from the group medians), R's `car::leveneTest` default.
- `welch_anova`: R's `oneway.test(value ~ group, var.equal = FALSE)` (pingouin `welch_anova`).
- `games_howell`: Welch t per pair with Welch-Satterthwaite df, p from the studentized range
  `ptukey(|t| sqrt(2), k, df)` (pingouin `pairwise_gameshowell`); diff = mean(group2) − mean(group1).
- `kruskal_wallis`: R's `kruskal.test` (scipy, tie-corrected).
- `dunn_test`: Dunn's z on mean ranks of the pooled sample with the tie correction, two-sided normal
  p, Holm-adjusted over all pairs (R: `dunn.test(..., method = "holm")` / by hand below).
- `friedman_test`: R's `friedman.test(value ~ group | block)` on complete blocks (pingouin).

Degenerate input returns a `GroupTest` with `ok == False` and the reason; tables raise ValueError.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis.stats import NAN, Checked, _groups, holm


@dataclass(frozen=True)
class GroupTest(Checked):
    """An omnibus test: statistic (F, H or chi²), its degrees of freedom and p."""

    name: str
    statistic: float
    df1: float
    df2: float
    p: float
    k: int
    n: int
    message: str | None = None


def _quiet():  # noqa: ANN202
    ctx = warnings.catch_warnings()
    ctx.__enter__()
    warnings.simplefilter("ignore")
    return ctx


def _split(data: pd.DataFrame) -> dict[str, np.ndarray]:
    return {g: v["value"].to_numpy(dtype=float) for g, v in data.groupby("group", sort=True)}


def _basic_problem(groups: dict[str, np.ndarray]) -> str | None:
    if len(groups) < 2:
        return f"fewer than 2 groups with data (groups: {sorted(groups)})"
    small = [g for g, v in groups.items() if v.size < 2]
    if small:
        return f"group(s) with fewer than 2 values: {', '.join(small)}"
    return None


def constant_groups(groups: dict[str, np.ndarray]) -> list[str]:
    """The groups whose values are all equal."""
    return [g for g, v in groups.items() if v.size and float(np.ptp(v)) == 0.0]


def levene_test(df: pd.DataFrame, dv: str = "value", between: str = "method") -> GroupTest:
    """Brown-Forsythe / Levene test of equal variances (median-centred)."""
    from scipy import stats

    data = _groups(df, dv, between)
    groups = _split(data)
    k, n = len(groups), len(data)
    problem = _basic_problem(groups)
    if problem is None and all(float(np.ptp(v)) == 0 for v in groups.values()):
        problem = "no variance within any group"
    if problem:
        return GroupTest("Levene (median)", NAN, k - 1, n - k, NAN, k, n, problem)
    res = stats.levene(*groups.values(), center="median")
    if not math.isfinite(float(res.statistic)):
        return GroupTest("Levene (median)", NAN, k - 1, n - k, NAN, k, n,
                         "every group's deviations from its median are constant")
    return GroupTest("Levene (median)", float(res.statistic), k - 1, n - k, float(res.pvalue), k, n)


def welch_anova(df: pd.DataFrame, dv: str = "value", between: str = "method") -> GroupTest:
    """Welch's heteroscedastic one-way ANOVA (needs variance within every group)."""
    import pingouin as pg

    data = _groups(df, dv, between)
    groups = _split(data)
    k, n = len(groups), len(data)
    problem = _basic_problem(groups)
    flat = constant_groups(groups)
    if problem is None and flat:
        problem = f"group(s) without variance ({', '.join(flat)}): Welch's weights are undefined"
    if problem:
        return GroupTest("Welch ANOVA", NAN, k - 1, NAN, NAN, k, n, problem)
    ctx = _quiet()
    try:
        table = pg.welch_anova(data=data, dv="value", between="group")
    finally:
        ctx.__exit__(None, None, None)
    return GroupTest("Welch ANOVA", float(table["F"].iloc[0]), float(table["ddof1"].iloc[0]),
                     float(table["ddof2"].iloc[0]), float(table["p_unc"].iloc[0]), k, n)


def games_howell(df: pd.DataFrame, dv: str = "value", between: str = "method") -> pd.DataFrame:
    """Games-Howell pairs (group1 < group2 sorted): diff = mean(group2) − mean(group1), t, df, p."""
    from scipy import stats

    data = _groups(df, dv, between)
    groups = _split(data)
    problem = _basic_problem(groups)
    flat = constant_groups(groups)
    if problem is None and flat:
        problem = f"group(s) without variance ({', '.join(flat)})"
    if problem:
        raise ValueError(f"Games-Howell not computed: {problem}")
    k = len(groups)
    rows = []
    for a, b in itertools.combinations(sorted(groups), 2):
        x, y = groups[a], groups[b]
        va, vb = x.var(ddof=1) / x.size, y.var(ddof=1) / y.size
        se = math.sqrt(va + vb)
        t = (y.mean() - x.mean()) / se
        dof = (va + vb) ** 2 / (va**2 / (x.size - 1) + vb**2 / (y.size - 1))
        p = float(stats.studentized_range.sf(abs(t) * math.sqrt(2), k, dof))
        rows.append((a, b, float(y.mean() - x.mean()), float(t), float(dof), min(1.0, p)))
    return pd.DataFrame(rows, columns=["group1", "group2", "diff", "t", "df", "p_adj"])


def kruskal_wallis(df: pd.DataFrame, dv: str = "value", between: str = "method") -> GroupTest:
    """Kruskal-Wallis rank-sum test (tie-corrected H, chi² with k − 1 df)."""
    from scipy import stats

    data = _groups(df, dv, between)
    groups = _split(data)
    k, n = len(groups), len(data)
    problem = _basic_problem(groups)
    if problem is None and float(np.ptp(data["value"].to_numpy())) == 0:
        problem = "all values are equal: no ranks to compare"
    if problem:
        return GroupTest("Kruskal-Wallis", NAN, k - 1, NAN, NAN, k, n, problem)
    res = stats.kruskal(*groups.values())
    return GroupTest("Kruskal-Wallis", float(res.statistic), k - 1, NAN, float(res.pvalue), k, n)


def dunn_test(df: pd.DataFrame, dv: str = "value", between: str = "method") -> pd.DataFrame:
    """Dunn's pairwise z on mean ranks (tie-corrected), Holm-adjusted over all pairs."""
    from scipy import stats

    data = _groups(df, dv, between)
    groups = _split(data)
    problem = _basic_problem(groups)
    values = data["value"].to_numpy(dtype=float)
    if problem is None and float(np.ptp(values)) == 0:
        problem = "all values are equal: no ranks to compare"
    if problem:
        raise ValueError(f"Dunn test not computed: {problem}")
    ranks = stats.rankdata(values)
    n = values.size
    _, ties = np.unique(values, return_counts=True)
    variance = n * (n + 1) / 12 - float(np.sum(ties**3 - ties)) / (12 * (n - 1))
    data = data.assign(rank=ranks)
    mean_rank = data.groupby("group")["rank"].mean()
    sizes = data.groupby("group").size()
    rows = []
    for a, b in itertools.combinations(sorted(groups), 2):
        z = (mean_rank[b] - mean_rank[a]) / math.sqrt(variance * (1 / sizes[a] + 1 / sizes[b]))
        rows.append((a, b, float(z), float(2 * stats.norm.sf(abs(z)))))
    out = pd.DataFrame(rows, columns=["group1", "group2", "z", "p"])
    out["p_adj"] = holm(out["p"].to_numpy())
    return out


def complete_blocks(df: pd.DataFrame, block: str = "seed", dv: str = "value",
                    between: str = "method") -> pd.DataFrame:
    """The (block, group, value) rows of the blocks that have exactly one value in every group."""
    data = pd.DataFrame({"block": df[block], "group": df[between].astype(str),
                         "value": pd.to_numeric(df[dv], errors="coerce")}).dropna()
    k = data["group"].nunique()
    counts = data.groupby("block")["group"].agg(["nunique", "size"])
    keep = counts[(counts["nunique"] == k) & (counts["size"] == k)].index
    return data[data["block"].isin(keep)].reset_index(drop=True)


def friedman_test(df: pd.DataFrame, block: str = "seed", dv: str = "value",
                  between: str = "method") -> GroupTest:
    """Friedman's rank test of the groups within blocks (complete blocks only)."""
    import pingouin as pg

    data = complete_blocks(df, block, dv, between)
    k, b = data["group"].nunique(), data["block"].nunique()
    if k < 2:
        return GroupTest("Friedman", NAN, max(k - 1, 0), NAN, NAN, k, b,
                         "fewer than 2 groups with complete blocks")
    if b < 2:
        return GroupTest("Friedman", NAN, k - 1, NAN, NAN, k, b,
                         f"fewer than 2 complete blocks ({block}s with a value in every group)")
    spread = data.groupby("block")["value"].agg(lambda v: float(np.ptp(v.to_numpy())))
    if float(spread.max()) == 0.0:
        return GroupTest("Friedman", NAN, k - 1, NAN, NAN, k, b,
                         f"every {block} gives all groups the same value: no ranks to compare")
    ctx = _quiet()
    try:
        table = pg.friedman(data=data, dv="value", within="group", subject="block")
    finally:
        ctx.__exit__(None, None, None)
    return GroupTest("Friedman", float(table["Q"].iloc[0]), float(table["ddof1"].iloc[0]), NAN,
                     float(table["p_unc"].iloc[0]), k, b)
