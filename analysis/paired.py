"""Within-subject comparisons of methods: descriptives per method and paired tests per pair.

The test of each pair is chosen by a stated rule (`TEST_RULE`): the paired differences are checked
for normality with Shapiro-Wilk; the paired t-test is the primary test when they pass (p ≥ .05),
the Wilcoxon signed-rank test when they fail or cannot be checked (fewer than 3 pairs, constant).
Both tests are always reported. `adjust_family` then Holm-corrects the primary p-values of a family
of comparisons (the caller states which).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from analysis.power import PairedPower, paired_sample_size
from analysis.stats import (
    EffectSizeCI,
    PairedTTest,
    ShapiroWilk,
    WilcoxonTest,
    cohen_dz_ci,
    holm,
    paired_ttest,
    shapiro_wilk,
    wilcoxon_signed_rank,
)

NORMALITY_ALPHA = 0.05
TEST_RULE = (
    "Shapiro-Wilk on the paired differences: p ≥ .05 → paired t-test is the primary test; "
    "p < .05 or normality not testable (fewer than 3 pairs, constant differences) → Wilcoxon "
    "signed-rank test (R's rule: exact p below 50 pairs without ties or zeros, else normal "
    "approximation with continuity correction). Both are shown."
)


@dataclass(frozen=True)
class Descriptive:
    """Mean and standard error (sd / sqrt(n), ddof = 1) of one method's participant values."""

    method: str
    n: int
    mean: float
    se: float

    @property
    def ci95(self) -> tuple[float, float]:
        """The t-based 95 % CI of the mean (NaN with fewer than 2 values)."""
        from scipy import stats

        if self.n < 2 or not math.isfinite(self.se):
            return (math.nan, math.nan)
        half = float(stats.t.ppf(0.975, self.n - 1)) * self.se
        return (self.mean - half, self.mean + half)


@dataclass(frozen=True)
class Comparison:
    """Paired tests of method_a vs method_b (difference a - b), effect size and sample sizes.

    `primary` is 't' or 'wilcoxon' by `TEST_RULE`; `p_holm` is set by `adjust_family` (NaN before).
    `power` is the n for 80 % power at the observed d_z, `power_bound` at the CI bound nearer 0.
    """

    method_a: str
    method_b: str
    n_pairs: int
    n_unpaired: int
    test: PairedTTest
    power: PairedPower
    wilcoxon: WilcoxonTest | None = None
    normality: ShapiroWilk | None = None
    dz: EffectSizeCI | None = None
    power_bound: PairedPower | None = None
    primary: str = "t"
    p_holm: float = math.nan

    @property
    def p_primary(self) -> float:
        """The p-value of the primary test (NaN when it is not computable)."""
        if self.primary == "wilcoxon":
            return self.wilcoxon.p if self.wilcoxon is not None and self.wilcoxon.ok else math.nan
        return self.test.p if self.test.ok else math.nan

    @property
    def primary_message(self) -> str | None:
        """Why the primary test is not computable, or None."""
        t = self.wilcoxon if self.primary == "wilcoxon" else self.test
        return None if t is None else t.message


def describe(values: pd.Series, method: str) -> Descriptive:
    """Mean and SE of the non-missing values (SE is NaN with fewer than 2 values; both NaN when a
    value is infinite: the paired tests name the row)."""
    v = pd.to_numeric(values, errors="coerce").dropna().astype(float)
    n = len(v)
    if np.isinf(v.to_numpy()).any():
        return Descriptive(method, n, math.nan, math.nan)
    mean = float(v.mean()) if n else math.nan
    se = float(v.std(ddof=1) / math.sqrt(n)) if n >= 2 else math.nan
    return Descriptive(method, n, mean, se)


def bound_power(dz: EffectSizeCI) -> PairedPower:
    """Participants for 80 % power at the CI bound of d_z nearer zero (not computable if the CI
    includes zero: a true effect of zero is then compatible with the data)."""
    if not dz.ok:
        return PairedPower(math.nan, 0.8, 0.05, math.nan, None, f"no d_z CI: {dz.message}")
    if dz.ci_low <= 0.0 <= dz.ci_high:
        return PairedPower(0.0, 0.8, 0.05, math.inf, None,
                           "the 95 % CI of d_z includes 0: no finite n")
    bound = dz.ci_low if dz.dz > 0 else dz.ci_high
    return paired_sample_size(bound)


def paired_comparison(a_values: np.ndarray, b_values: np.ndarray, a: str, b: str,
                      n_unpaired: int = 0, labels: list[str] | None = None) -> Comparison:
    """Every paired statistic of `a_values` vs `b_values` (complete pairs, same order; `labels`
    name the pairs in messages, e.g. a refused infinite value)."""
    test = paired_ttest(a_values, b_values, labels)
    d = np.asarray(a_values, float) - np.asarray(b_values, float)
    normality = shapiro_wilk(d, labels)
    wilcoxon = wilcoxon_signed_rank(a_values, b_values, labels)
    dz = cohen_dz_ci(d, labels=labels)
    primary = "t" if normality.ok and normality.p >= NORMALITY_ALPHA else "wilcoxon"
    return Comparison(a, b, int(d.size), n_unpaired, test, paired_sample_size(test.cohen_dz),
                      wilcoxon, normality, dz, bound_power(dz), primary)


def wide_values(long: pd.DataFrame, value: str = "value", unit: str = "session_id") -> pd.DataFrame:
    """One row per unit, one column per method (mean over duplicate rows)."""
    return long.pivot_table(index=unit, columns="method", values=value, aggfunc="mean")


def compare_methods(
    long: pd.DataFrame, methods: list[str], value: str = "value", unit: str = "session_id"
) -> tuple[list[Descriptive], list[Comparison]]:
    """Descriptives per method and paired tests for every pair (in `methods` order).

    `long` has one row per (unit, method) with a `value`; units missing a value for one method
    of a pair are left out of that pair's test and counted in `n_unpaired`.
    """
    wide = wide_values(long, value, unit)
    present = [m for m in methods if m in wide.columns]
    descriptives = [describe(wide[m], m) for m in present]
    comparisons = []
    for a, b in itertools.combinations(present, 2):
        pair = wide[[a, b]].dropna()
        either = wide[[a, b]].notna().any(axis=1).sum()
        labels = [f"{unit.removesuffix('_id')} {i}" for i in pair.index]
        comparisons.append(paired_comparison(pair[a].to_numpy(), pair[b].to_numpy(), a, b,
                                             int(either - len(pair)), labels))
    return descriptives, comparisons


def adjust_family(comparisons: list[Comparison]) -> list[Comparison]:
    """The comparisons with `p_holm` = Holm-adjusted primary p over the whole list (the family);
    comparisons whose primary test is not computable stay NaN and are not counted."""
    if not comparisons:
        return []
    adjusted = holm([c.p_primary for c in comparisons])
    return [replace(c, p_holm=float(p)) for c, p in zip(comparisons, adjusted)]
