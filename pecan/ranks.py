"""Rank correlation for the metrics: Spearman's rho on the ~10^6 pairwise distances of a
benchmark set, with the values of scipy's and a fraction of its time."""

from __future__ import annotations

import numpy as np


def average_ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n of a finite 1-D array, ties given the mean of their ranks: the values of
    `scipy.stats.rankdata(x)` (method "average"), from an unstable sort, which tie averaging makes
    irrelevant. On the ~10^6 pairwise distances of a benchmark set it is 3-5x faster than
    `rankdata`, whose stable sort dominates the evaluation of a trained model."""
    x = np.asarray(x)
    n = x.size
    if x.ndim != 1 or n == 0:
        raise ValueError(f"average_ranks needs a non-empty 1-D array; got shape {x.shape}")
    order = np.argsort(x)
    sorted_x = x[order]
    starts_group = np.empty(n, dtype=bool)
    starts_group[0] = True
    np.not_equal(sorted_x[1:], sorted_x[:-1], out=starts_group[1:])
    starts = np.flatnonzero(starts_group)
    ends = np.append(starts[1:], n)
    ranks = np.empty(n, dtype=np.float64)
    ranks[order] = np.repeat((starts + ends + 1) / 2.0, ends - starts)  # exact: halves of integers
    return ranks


def abs_spearman(x: np.ndarray, y: np.ndarray) -> float:
    """|Spearman rank correlation| of two finite 1-D arrays of one length, bit for bit the value of
    `abs(scipy.stats.spearmanr(x, y).statistic)` (the Pearson correlation of the average ranks,
    through the same `np.corrcoef`). NaN when either array is constant; callers test for that."""
    x, y = np.asarray(x), np.asarray(y)
    if x.shape != y.shape:
        raise ValueError(f"abs_spearman needs arrays of one shape; got {x.shape} and {y.shape}")
    with np.errstate(invalid="ignore", divide="ignore"):
        return float(abs(np.corrcoef(np.stack([average_ranks(x), average_ranks(y)]))[1, 0]))
