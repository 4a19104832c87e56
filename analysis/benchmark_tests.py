"""Fast array versions of the benchmark's tests (hundreds of metrics per report).

Each gives R's numbers (checked in tests/analysis/test_analysis_benchmark_tests_vs_r.py) with
numpy and scipy's distributions, without the per-call data-frame work of `analysis.stats` and
`analysis.group_tests` (whose results they equal; those stay the study report's):

- `oneway_anova`: R's `summary(aov(value ~ group))` F, df, p and eta² = SS_between / SS_total;
- `friedman`: R's `friedman.test(y ~ group | block)` (mid-ranks within blocks, tie-corrected);
- `signed_rank`: R's `wilcox.test(x, y, paired = TRUE)`: the exact p (R's `psignrank`) with fewer
  than 50 non-zero differences and no ties or zeros, else the normal approximation with R's
  continuity and tie corrections.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy import stats

from analysis.group_tests import GroupTest
from analysis.stats import Anova, WilcoxonTest

NAN = math.nan


def oneway_anova(groups: list[np.ndarray]) -> Anova:
    """Classic one-way ANOVA of the finite values of `groups` (one array per group)."""
    groups = [g[np.isfinite(g)] for g in groups]
    groups = [g for g in groups if g.size]
    k = len(groups)
    n = int(sum(g.size for g in groups))
    problem = None
    if k < 2:
        problem = f"fewer than 2 groups with data ({k})"
    elif n - k < 1:
        problem = f"too few observations ({n} in {k} groups): no within-group degrees of freedom"
    elif max(float(np.ptp(g)) for g in groups) == 0.0:
        problem = "no variance within any group: F is undefined"
    if problem:
        return Anova(NAN, max(k - 1, 0), max(n - k, 0), NAN, NAN, n, problem)
    grand = float(np.concatenate(groups).mean())
    ss_b = float(sum(g.size * (g.mean() - grand) ** 2 for g in groups))
    ss_w = float(sum(((g - g.mean()) ** 2).sum() for g in groups))
    f = (ss_b / (k - 1)) / (ss_w / (n - k))
    return Anova(f, k - 1, n - k, float(stats.f.sf(f, k - 1, n - k)), ss_b / (ss_b + ss_w), n)


def friedman(table: np.ndarray) -> GroupTest:
    """Friedman's test of the columns (groups) of `table` within its rows (complete blocks)."""
    b, k = table.shape if table.ndim == 2 else (0, 0)
    if k < 2:
        return GroupTest("Friedman", NAN, max(k - 1, 0), NAN, NAN, k, b, "fewer than 2 groups with complete blocks")
    if b < 2:
        return GroupTest("Friedman", NAN, k - 1, NAN, NAN, k, b,
                         "fewer than 2 complete blocks (seeds with a value in every group)")
    if float(np.ptp(table, axis=1).max()) == 0.0:
        return GroupTest("Friedman", NAN, k - 1, NAN, NAN, k, b,
                         "every seed gives all groups the same value: no ranks to compare")
    ranks = stats.rankdata(table, axis=1)
    ties = 0.0
    for row in table:
        _, counts = np.unique(row, return_counts=True)
        ties += float(np.sum(counts**3 - counts))
    r = ranks.sum(axis=0)
    q = 12 * float(np.sum((r - b * (k + 1) / 2) ** 2)) / (b * k * (k + 1) - ties / (k - 1))
    return GroupTest("Friedman", q, k - 1, NAN, float(stats.chi2.sf(q, k - 1)), k, b)


@lru_cache(maxsize=64)
def _signed_rank_cdf(n: int) -> np.ndarray:
    """P(V <= v), v = 0..n(n+1)/2, of the signed-rank statistic of n untied differences."""
    top = n * (n + 1) // 2
    counts = np.zeros(top + 1)
    counts[0] = 1.0
    for i in range(1, n + 1):
        counts[i:] = counts[i:] + counts[:-i].copy()
    return np.cumsum(counts) / 2.0**n


def signed_rank(x: np.ndarray, y: np.ndarray) -> WilcoxonTest:
    """Two-sided paired Wilcoxon signed-rank test of `x` vs `y` (differences x - y; finite pairs)."""
    keep = np.isfinite(x) & np.isfinite(y)
    d = (x - y)[keep]
    n = int(d.size)
    if n < 2:
        return WilcoxonTest(NAN, NAN, n, 0, False, False, 0, f"fewer than 2 complete pairs (n = {n})")
    zeros = int(np.sum(d == 0))
    d = d[d != 0]
    m = int(d.size)
    if m == 0:
        return WilcoxonTest(NAN, NAN, n, 0, False, False, zeros,
                            f"all {n} differences are zero: no signed ranks")
    ranks = stats.rankdata(np.abs(d))
    v = float(ranks[d > 0].sum())
    ties = bool(np.unique(np.abs(d)).size < m)
    exact = m < 50 and not ties and zeros == 0
    if exact:
        cdf = _signed_rank_cdf(m)
        vi = int(round(v))
        top = m * (m + 1) // 2
        if v > top / 2:  # R: p = 2 * P(V >= v) = 2 * (1 - P(V <= v - 1))
            p = 2 * (1.0 - cdf[vi - 1])
        else:  # p = 2 * P(V <= v)
            p = 2 * cdf[vi]
    else:
        _, counts = np.unique(ranks, return_counts=True)
        sigma = math.sqrt(m * (m + 1) * (2 * m + 1) / 24 - float(np.sum(counts**3 - counts)) / 48)
        z = v - m * (m + 1) / 4
        z = (z - math.copysign(0.5, z) if z != 0 else 0.0) / sigma
        p = float(2 * min(stats.norm.cdf(z), stats.norm.sf(z)))
    return WilcoxonTest(v, min(1.0, float(p)), n, m, exact, ties, zeros)
