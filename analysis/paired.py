"""Within-subject comparisons of methods: descriptives per method and paired tests per pair.

Every comparison gets both a paired t-test and a Wilcoxon signed-rank test. Which one is primary
is declared per measure before the data are seen (`analysis/primary_tests.toml`, read by
`declared_primary_tests`), never chosen from the data; the other is a sensitivity result.
`adjust_family` then Holm-corrects the primary p-values of a family of comparisons (the caller
states which).
"""

from __future__ import annotations

import itertools
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.power import PairedPower, paired_sample_size
from analysis.stats import (
    EffectSizeCI,
    PairedTTest,
    WilcoxonTest,
    cohen_dz_ci,
    holm,
    paired_ttest,
    wilcoxon_signed_rank,
)

PRIMARY_TESTS_FILE = Path(__file__).with_name("primary_tests.toml")
TESTS = {"t": "paired t", "wilcoxon": "Wilcoxon"}
TEST_RULE = (
    "The primary test of each measure is declared before the data in analysis/primary_tests.toml "
    "(column 'Primary test'); the other paired test is a sensitivity result. The Wilcoxon "
    "signed-rank test follows R: exact p below 50 pairs without ties or zeros, else the normal "
    "approximation with continuity correction."
)


def declared_primary_tests(path: Path = PRIMARY_TESTS_FILE) -> dict[str, str]:
    """The declared primary test per measure key ('t' or 'wilcoxon'); ValueError naming a bad
    entry (the file is data: a typo must not silently change the analysis)."""
    try:
        table = tomllib.loads(path.read_text(encoding="utf-8")).get("primary")
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"cannot read the primary tests {path}: {exc}") from exc
    if not isinstance(table, dict) or not table:
        raise ValueError(f"{path}: no [primary] table of measure = test")
    bad = {k: v for k, v in table.items() if v not in TESTS}
    if bad:
        raise ValueError(f"{path}: unknown test(s) {bad}; use one of {sorted(TESTS)}")
    return {str(k): str(v) for k, v in table.items()}


def primary_for(key: str, declared: Mapping[str, str]) -> str:
    """The declared primary test of measure `key`; ValueError when it has none."""
    if key not in declared:
        raise ValueError(f"no primary test declared for measure {key!r} "
                         f"(declared: {', '.join(sorted(declared))})")
    return declared[key]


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

    `primary` is 't' or 'wilcoxon', as declared for the measure; `p_holm` is set by `adjust_family` (NaN before).
    `power` is the n for 80 % power at the observed d_z, `power_bound` at the CI bound nearer 0.
    """

    method_a: str
    method_b: str
    n_pairs: int
    n_unpaired: int
    test: PairedTTest
    power: PairedPower
    wilcoxon: WilcoxonTest | None = None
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
                      n_unpaired: int = 0, labels: list[str] | None = None,
                      primary: str = "t") -> Comparison:
    """Every paired statistic of `a_values` vs `b_values` (complete pairs, same order; `labels`
    name the pairs in messages, e.g. a refused infinite value); `primary` is the declared test."""
    if primary not in TESTS:
        raise ValueError(f"unknown primary test {primary!r}; use one of {sorted(TESTS)}")
    test = paired_ttest(a_values, b_values, labels)
    d = np.asarray(a_values, float) - np.asarray(b_values, float)
    wilcoxon = wilcoxon_signed_rank(a_values, b_values, labels)
    dz = cohen_dz_ci(d, labels=labels)
    return Comparison(a, b, int(d.size), n_unpaired, test, paired_sample_size(test.cohen_dz),
                      wilcoxon, dz, bound_power(dz), primary)


def wide_values(long: pd.DataFrame, value: str = "value", unit: str = "session_id") -> pd.DataFrame:
    """One row per unit, one column per method (mean over duplicate rows)."""
    return long.pivot_table(index=unit, columns="method", values=value, aggfunc="mean")


def compare_methods(
    long: pd.DataFrame, methods: list[str], value: str = "value", unit: str = "session_id",
    primary: str = "t",
) -> tuple[list[Descriptive], list[Comparison]]:
    """Descriptives per method and paired tests for every pair (in `methods` order), `primary`
    the measure's declared primary test.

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
                                             int(either - len(pair)), labels, primary))
    return descriptives, comparisons


def adjust_family(comparisons: list[Comparison]) -> list[Comparison]:
    """The comparisons with `p_holm` = Holm-adjusted primary p over the whole list (the family);
    comparisons whose primary test is not computable stay NaN and are not counted."""
    if not comparisons:
        return []
    adjusted = holm([c.p_primary for c in comparisons])
    return [replace(c, p_holm=float(p)) for c, p in zip(comparisons, adjusted)]
