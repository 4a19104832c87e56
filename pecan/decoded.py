"""Decoder-side metrics: what a participant meets when they click the canonical space (SPEC §3).

The encoder metrics (`pecan.metrics`) grade where demonstrations land in the latent space. A
participant never sees that: they pick a latent point, the robot decodes it in every task, and
they watch the decoded behaviour. These metrics decode a grid of latent points in every task,
measure each decoded trajectory's style with the environment's own measure, and ask:

- **agreement**: does one point give the same style in every task (within the study's tolerance
  on every style dimension)? With the median and 90th-percentile cross-task spread (max − min
  over tasks) per style dimension, in the style's units.
- **monotonicity**: per task, |Spearman| between pairwise latent distances and pairwise measured
  style distances (each style dimension divided by its demonstrated range), over the grid; and
  the fraction of axis-aligned grid lines along which the style dimension aligned with that
  latent axis changes monotonically (reversals smaller than `slack` × tolerance ignored).
- **coverage**: per task, the fraction of cells of the demonstrated style box (`coverage_bins`
  per dimension) that some decoded point reaches; **out of range**: the fraction of decoded
  styles outside the demonstrated range by more than the tolerance.

A point that decodes to NaN, or whose trajectory the measure cannot score (it raises or returns
NaN), counts as a miss: it agrees nowhere, lies out of range, and reaches no cell. Misses are
counted (`n_missing`) and warned about, never dropped.

Everything here is arrays in, arrays out: the environment supplies `measure(states, task)`.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import pdist

from pecan.ranks import abs_spearman

Measure = Callable[[np.ndarray, int], np.ndarray]
"""measure(states (M, T, D), task k) -> (M, S) styles in their units; NaN rows = unmeasurable."""

Decoder = Callable[[np.ndarray], np.ndarray]
"""decode(z (M, d)) -> (M, n_tasks, T, D) states, task k in the order `measure` expects."""


def latent_grid(style_dim: int, points_per_dim: int = 9, low: float = -1.0, high: float = 1.0) -> np.ndarray:
    """Regular grid over [low, high]^d, `points_per_dim` per axis, in itertools.product order
    (the last axis varies fastest): (points_per_dim ** d, d)."""
    if style_dim < 1 or points_per_dim < 2:
        raise ValueError(f"need style_dim >= 1 and points_per_dim >= 2; got {style_dim}, {points_per_dim}")
    axis = np.linspace(low, high, points_per_dim)
    return np.array(list(itertools.product(axis, repeat=style_dim)), dtype=np.float64)


@dataclass(frozen=True)
class DecodedMetrics:
    """Decoder-side figures over one latent grid (see the module docstring). Per-task arrays are in
    the task order of the styles given; per-dimension arrays in the style's units."""

    agreement: float
    spread_median: tuple[float, ...]  # over the points measured in every task
    spread_p90: tuple[float, ...]
    monotonicity: tuple[float, ...]  # per task
    line_monotone: tuple[float, ...]  # per task: fraction of grid lines monotone in the aligned style
    coverage: tuple[float, ...]  # per task
    out_of_range: float
    n_points: int
    n_missing: int  # decoded (point, task) pairs that could not be measured

    def flat(self, prefix: str = "decoded_") -> dict[str, float]:
        """One number per column (for CSVs): per-dimension spreads as `<prefix>spread_median_<k>`,
        per-task figures summarised by their minimum (monotonicity, line_monotone) or mean (coverage)."""
        out = {
            f"{prefix}agreement": self.agreement,
            f"{prefix}monotonicity": float(min(self.monotonicity)),
            f"{prefix}line_monotone": float(min(self.line_monotone)),
            f"{prefix}coverage": float(np.mean(self.coverage)),
            f"{prefix}out_of_range": self.out_of_range,
            f"{prefix}missing": float(self.n_missing),
        }
        for k, (m, p) in enumerate(zip(self.spread_median, self.spread_p90)):
            out[f"{prefix}spread_median_{k}"] = m
            out[f"{prefix}spread_p90_{k}"] = p
        return out



def _check_box(style_low: object, style_high: object, tolerance: object, s: int) -> tuple[np.ndarray, ...]:
    lo = np.asarray(style_low, dtype=np.float64).reshape(-1)
    hi = np.asarray(style_high, dtype=np.float64).reshape(-1)
    tol = np.asarray(tolerance, dtype=np.float64).reshape(-1)
    for name, arr in (("style_low", lo), ("style_high", hi), ("tolerance", tol)):
        if arr.shape != (s,):
            raise ValueError(f"{name} must have one entry per style dimension ({s}); got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite; got {arr.tolist()}")
    if np.any(hi <= lo):
        raise ValueError(f"style_high must exceed style_low in every dimension; got {lo.tolist()} .. {hi.tolist()}")
    if np.any(tol < 0):
        raise ValueError(f"tolerance must be >= 0; got {tol.tolist()}")
    return lo, hi, tol


def _grid_lines(grid: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """Axis-aligned lines of a product grid: (axis j, point indices ordered along axis j)."""
    d = grid.shape[1]
    levels = [np.unique(grid[:, j]) for j in range(d)]
    shape = tuple(len(v) for v in levels)
    if int(np.prod(shape)) != len(grid):
        return []  # not a full product grid: no lines
    pos = np.stack([np.searchsorted(levels[j], grid[:, j]) for j in range(d)], axis=1)
    index = np.full(shape, -1, dtype=np.int64)
    index[tuple(pos.T)] = np.arange(len(grid))
    if np.any(index < 0):
        return []
    lines = []
    for j in range(d):
        moved = np.moveaxis(index, j, -1).reshape(-1, shape[j])
        lines.extend((j, row) for row in moved)
    return lines


def _monotone(values: np.ndarray, slack: float) -> bool:
    """Whether `values` is non-decreasing or non-increasing, ignoring reversals <= slack."""
    if np.any(~np.isfinite(values)):
        return False
    steps = np.diff(values)
    return bool(np.all(steps >= -slack) or np.all(steps <= slack))


def _axis_alignment(grid: np.ndarray, styles: np.ndarray) -> np.ndarray:
    """For each latent axis, the style dimension it is aligned with (one-to-one where possible,
    by |Spearman| over the grid's measured points; Hungarian assignment)."""
    d, s = grid.shape[1], styles.shape[1]
    ok = np.all(np.isfinite(styles), axis=1)
    r = np.zeros((d, s))
    for j in range(d):
        for k in range(s):
            if ok.sum() >= 3 and np.ptp(styles[ok, k]) > 0 and np.ptp(grid[ok, j]) > 0:
                r[j, k] = abs_spearman(grid[ok, j], styles[ok, k])
    align = np.argmax(r, axis=1)
    if d <= s:
        rows, cols = linear_sum_assignment(np.nan_to_num(r), maximize=True)
        align[rows] = cols
    return align


def decoded_metrics_from_styles(
    grid: object,
    styles: object,
    style_low: object,
    style_high: object,
    tolerance: object,
    coverage_bins: int | None = None,
    slack: float = 0.1,
) -> DecodedMetrics:
    """The decoder-side metrics from measured styles.

    grid: (M, d) latent points; styles: (M, n_tasks, S) the style measured on each point's decoded
    trajectory in each task (NaN = unmeasurable, counted as a miss); style_low/high (S,) the
    demonstrated range and tolerance (S,) the study's "same style" tolerance, in the style's units.
    coverage_bins: cells per style dimension (default: half the grid's points per axis, >= 2).
    slack: along a grid line, reversals up to slack × tolerance still count as monotone.
    """
    z = np.asarray(grid, dtype=np.float64)
    if z.ndim != 2 or len(z) < 3:
        raise ValueError(f"grid must be (M >= 3, d); got shape {z.shape}")
    y = np.asarray(styles, dtype=np.float64)
    if y.ndim != 3 or y.shape[0] != len(z) or y.shape[1] < 1:
        raise ValueError(f"styles must be (M={len(z)}, n_tasks, S); got shape {y.shape}")
    m, n_tasks, s = y.shape
    lo, hi, tol = _check_box(style_low, style_high, tolerance, s)
    span = hi - lo
    missing = ~np.all(np.isfinite(y), axis=2)  # (M, n_tasks)
    n_missing = int(missing.sum())

    # agreement and spread across tasks
    spread = np.ptp(np.where(missing[..., None], np.nan, y), axis=1)  # (M, S), NaN where any task missed
    agree = np.all(spread <= tol + 1e-9, axis=1) & ~missing.any(axis=1)
    if n_tasks == 1:
        agree = ~missing[:, 0]
    # spreads over the points measured in every task (the misses are in agreement and n_missing)
    measured = np.all(np.isfinite(spread), axis=1)
    spread_median = tuple(float(np.median(spread[measured, k])) if measured.any() else float("nan") for k in range(s))
    spread_p90 = tuple(float(np.percentile(spread[measured, k], 90)) if measured.any() else float("nan")
                       for k in range(s))

    # monotonicity per task
    points_per_axis = max(len(np.unique(z[:, j])) for j in range(z.shape[1]))
    bins = coverage_bins or max(2, points_per_axis // 2)
    lines = _grid_lines(z)
    mono, line_mono, coverage = [], [], []
    for k in range(n_tasks):
        yk = y[:, k, :]
        ok = ~missing[:, k]
        if ok.sum() >= 3:
            d_lat, d_sty = pdist(z[ok]), pdist((yk[ok] - lo) / span)
            rho = 0.0 if np.ptp(d_lat) == 0 or np.ptp(d_sty) == 0 else abs_spearman(d_lat, d_sty)
        else:
            rho = 0.0
        # a miss anywhere breaks the rank comparison for that point: scale by the measured share
        mono.append(float(rho) * float(ok.mean()))
        if lines:
            align = _axis_alignment(z, yk)
            good = [_monotone(yk[idx, align[j]], slack * float(tol[align[j]])) for j, idx in lines]
            line_mono.append(float(np.mean(good)))
        else:
            line_mono.append(float("nan"))
        inside = np.all((yk[ok] >= lo - 1e-9) & (yk[ok] <= hi + 1e-9), axis=1)
        # a style exactly at the top edge belongs to the last cell
        cells = np.clip(np.floor((yk[ok][inside] - lo) / span * bins).astype(np.int64), 0, bins - 1)
        reached = {tuple(c) for c in cells}
        coverage.append(len(reached) / bins**s)

    outside = np.any((y < lo - tol - 1e-9) | (y > hi + tol + 1e-9), axis=2) | missing
    if n_missing:
        warnings.warn(
            f"{n_missing} of {m * n_tasks} decoded (point, task) trajectories could not be measured; "
            "they count as misses (no agreement, out of range)",
            stacklevel=2,
        )
    return DecodedMetrics(
        agreement=float(agree.mean()),
        spread_median=spread_median,
        spread_p90=spread_p90,
        monotonicity=tuple(mono),
        line_monotone=tuple(line_mono),
        coverage=tuple(coverage),
        out_of_range=float(outside.mean()),
        n_points=m,
        n_missing=n_missing,
    )


def measure_decoded(decode: Decoder, measure: Measure, grid: np.ndarray, n_tasks: int, n_styles: int) -> np.ndarray:
    """Decode every grid point in every task and measure it: (M, n_tasks, n_styles), NaN where the
    decoded trajectory is non-finite or the measure raises ValueError or returns non-finite values."""
    z = np.asarray(grid, dtype=np.float64)
    states = np.asarray(decode(z), dtype=np.float64)
    if states.ndim != 4 or states.shape[:2] != (len(z), n_tasks):
        raise ValueError(f"decode must return (M={len(z)}, n_tasks={n_tasks}, T, D); got {states.shape}")
    out: list[np.ndarray] = []
    for k in range(n_tasks):
        sk = states[:, k]
        good = np.all(np.isfinite(sk.reshape(len(z), -1)), axis=1)
        styles = None
        if good.any():
            try:
                measured = np.asarray(measure(sk[good], k), dtype=np.float64)
            except ValueError:
                measured = None
            if measured is not None:
                if measured.shape != (int(good.sum()), n_styles):
                    raise ValueError(f"measure must return ({int(good.sum())}, {n_styles}); got {measured.shape}")
                styles = np.full((len(z), n_styles), np.nan)
                styles[good] = np.where(np.isfinite(measured), measured, np.nan)
        out.append(styles if styles is not None else np.full((len(z), n_styles), np.nan))
    return np.stack(out, axis=1)


def per_point_measure(measure_one: Callable[[np.ndarray, int], object], n_styles: int) -> Measure:
    """Lift a measure of one trajectory (states (T, D), task) -> style (n_styles,) to a batch
    `Measure`; a trajectory it cannot score (ValueError, non-finite result) gets a NaN row."""

    def measure(states: np.ndarray, task: int) -> np.ndarray:
        rows: list[np.ndarray | None] = []
        for traj in states:
            try:
                val = np.asarray(measure_one(traj, task), dtype=np.float64).reshape(-1)
            except ValueError:
                val = None
            ok = val is not None and val.shape == (n_styles,) and bool(np.all(np.isfinite(val)))
            rows.append(val if ok else None)
        return np.stack([r if r is not None else np.full(n_styles, np.nan) for r in rows])

    return measure


def decoded_metrics(
    decode: Decoder,
    measure: Measure,
    n_tasks: int,
    style_low: object,
    style_high: object,
    tolerance: object,
    grid: np.ndarray | None = None,
    style_dim: int | None = None,
    points_per_dim: int = 9,
    coverage_bins: int | None = None,
    slack: float = 0.1,
) -> DecodedMetrics:
    """Decode `grid` (default: `latent_grid(style_dim, points_per_dim)`) in every task, measure
    each trajectory with `measure`, and score it with `decoded_metrics_from_styles`."""
    if grid is None:
        if style_dim is None:
            raise ValueError("give a grid or the style_dim to build one")
        grid = latent_grid(style_dim, points_per_dim)
    n_styles = int(np.asarray(style_low, dtype=np.float64).reshape(-1).size)
    styles = measure_decoded(decode, measure, grid, n_tasks, n_styles)
    return decoded_metrics_from_styles(grid, styles, style_low, style_high, tolerance, coverage_bins, slack)


def reference_styles(kind: str, grid: object, style_low: object, style_high: object, n_tasks: int,
                     demo_styles: object | None = None, rng: np.random.Generator | None = None) -> np.ndarray:
    """Styles (M, n_tasks, S) of reference decoders, to put floors and a ceiling beside a model:

    - "ceiling": every point decodes, in every task, the style its position maps to linearly in
      the demonstrated box (a perfect canonical space);
    - "random": every (point, task) decodes the style of a random demonstration (`demo_styles`,
      (N, S)) independently (the floor of a space with no structure; needs `rng`);
    - "corner": every point decodes its own quadrant's extreme corner of the box in every task
      (a space that knows only the labelled extremes).
    """
    z = np.asarray(grid, dtype=np.float64)
    lo = np.asarray(style_low, dtype=np.float64).reshape(-1)
    hi = np.asarray(style_high, dtype=np.float64).reshape(-1)
    if z.shape[1] != len(lo):
        raise ValueError(f"reference styles need a grid of the style's dimension {len(lo)}; got {z.shape[1]}")
    if kind == "ceiling":
        one = lo + (z + 1.0) / 2.0 * (hi - lo)
    elif kind == "corner":
        one = np.where(z >= 0, hi, lo)
    elif kind == "random":
        if rng is None or demo_styles is None:
            raise ValueError("the random reference needs demo_styles and an rng")
        demos = np.asarray(demo_styles, dtype=np.float64)
        pick = rng.integers(0, len(demos), size=(len(z), n_tasks))
        return demos[pick]
    else:
        raise ValueError(f"unknown reference {kind!r}; valid: ceiling, random, corner")
    return np.repeat(one[:, None, :], n_tasks, axis=1)
