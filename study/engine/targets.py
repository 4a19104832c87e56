"""Deterministic target sampling: uniform within the style range, away from the training demos.

Seeded per participant: the generator is `numpy.random.default_rng(SeedSequence([seed,
crc32(method), kind]))`, so the same participant always gets the same targets for a block.
"""

from __future__ import annotations

import zlib

import numpy as np

MAX_TRIES = 2000


def block_rng(seed: int, method: str, kind: str, extra: int = 0) -> np.random.Generator:
    """The generator of one block's targets (stable across processes and restarts)."""
    kind_code = {"test": 0, "practice": 1}[kind]
    return np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, zlib.crc32(method.encode()), kind_code, extra]))


def sample_style(
    rng: np.random.Generator,
    ranges: list[tuple[float, float]],
    margin: float,
    demos: np.ndarray,
    min_distance: float,
) -> tuple[float, ...]:
    """A style uniform in `ranges` shrunk by `margin`·width at each end, at least `min_distance`
    (Euclidean in units of each range's width for 2D, style units for 1D) from every row of `demos`.

    Falls back to the farthest of the candidates drawn when no candidate is far enough.
    """
    lo = np.array([a + margin * (b - a) for a, b in ranges])
    hi = np.array([b - margin * (b - a) for a, b in ranges])
    width = np.array([b - a for a, b in ranges]) if len(ranges) > 1 else np.ones(1)
    demos = np.asarray(demos, dtype=np.float64).reshape(-1, len(ranges))
    best, best_d = None, -1.0
    for _ in range(MAX_TRIES):
        x = rng.uniform(lo, hi)
        d = float(np.min(np.linalg.norm((demos - x) / width, axis=1))) if len(demos) else np.inf
        if d >= min_distance:
            return tuple(float(v) for v in x)
        if d > best_d:
            best, best_d = x, d
    return tuple(float(v) for v in best)
