"""Within-subject comparisons of methods: descriptives per method and paired tests per pair."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import pandas as pd

from analysis.power import PairedPower, paired_sample_size
from analysis.stats import PairedTTest, paired_ttest


@dataclass(frozen=True)
class Descriptive:
    """Mean and standard error (sd / sqrt(n), ddof = 1) of one method's participant values."""

    method: str
    n: int
    mean: float
    se: float


@dataclass(frozen=True)
class Comparison:
    """A paired t-test of method_a vs method_b (difference a - b) and the sample size for 80 %."""

    method_a: str
    method_b: str
    n_pairs: int
    n_unpaired: int
    test: PairedTTest
    power: PairedPower


def describe(values: pd.Series, method: str) -> Descriptive:
    """Mean and SE of the finite values (SE is NaN with fewer than 2 values)."""
    v = pd.to_numeric(values, errors="coerce").dropna().astype(float)
    n = len(v)
    mean = float(v.mean()) if n else math.nan
    se = float(v.std(ddof=1) / math.sqrt(n)) if n >= 2 else math.nan
    return Descriptive(method, n, mean, se)


def compare_methods(
    long: pd.DataFrame, methods: list[str], value: str = "value", unit: str = "session_id"
) -> tuple[list[Descriptive], list[Comparison]]:
    """Descriptives per method and a paired test for every pair (in `methods` order).

    `long` has one row per (unit, method) with a `value`; units missing a value for one method
    of a pair are left out of that pair's test and counted in `n_unpaired`.
    """
    wide = long.pivot_table(index=unit, columns="method", values=value, aggfunc="mean")
    present = [m for m in methods if m in wide.columns]
    descriptives = [describe(wide[m], m) for m in present]
    comparisons = []
    for a, b in itertools.combinations(present, 2):
        pair = wide[[a, b]].dropna()
        either = wide[[a, b]].notna().any(axis=1).sum()
        test = paired_ttest(pair[a].to_numpy(), pair[b].to_numpy())
        comparisons.append(
            Comparison(a, b, len(pair), int(either - len(pair)), test, paired_sample_size(test.cohen_dz))
        )
    return descriptives, comparisons
