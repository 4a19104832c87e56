"""The PECAN canonical square: a click anywhere in it picks z ∈ [-1, 1]² (drawn by the browser
component `study.app.browser_clock.square`, snapped to a GRID × GRID lattice, a resolution of
2/(GRID − 1)).

The space is learned, so its axes have no units of their own; `axis_hints` writes along each edge
the style dimension that changes most along that axis, with the corners' values (e.g.
"← 52 km/h · max speed · 81 km/h →"), from the study domain's names and units.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from study.domain import StudyDomain

GRID = 51


def _side_means(styles: Mapping[tuple[float, float], Sequence[Sequence[float]]], axis: int, dim: int) -> tuple[float, float]:
    """Mean of dimension `dim` over the measured styles of the low (−1) and high (+1) corners
    along `axis` (0: x, 1: y); NaN for a side with none."""
    sides = []
    for side in (-1.0, 1.0):
        vals = [float(s[dim]) for z, per_task in styles.items() if z[axis] == side
                for s in per_task if len(s) > dim and np.isfinite(s[dim])]
        sides.append(float(np.mean(vals)) if vals else float("nan"))
    return sides[0], sides[1]


def axis_hints(domain: StudyDomain, styles: Mapping[tuple[float, float], Sequence[Sequence[float]]]) -> dict[str, dict[str, str]]:
    """{"x": {"low", "high", "name"}, "y": {...}}: per axis of the square the style dimension that
    changes most along it (change between the two sides' corner means, relative to the
    dimension's range; each dimension on one axis), with its values at the two sides.

    `styles`: per corner z, the measured styles in each task (a task that could not be measured
    gives ()). An axis without measured corners gets no hint."""
    dims = list(domain.dims)
    change = np.full((2, len(dims)), np.nan)
    means: dict[tuple[int, int], tuple[float, float]] = {}
    for axis in (0, 1):
        for k, d in enumerate(dims):
            lo, hi = _side_means(styles, axis, k)
            means[axis, k] = (lo, hi)
            change[axis, k] = abs(hi - lo) / max(d.high - d.low, 1e-12)
    if len(dims) >= 2:  # the assignment of dimensions to axes with the larger total change
        straight, swapped = np.nansum([change[0, 0], change[1, 1]]), np.nansum([change[0, 1], change[1, 0]])
        chosen = {0: 0, 1: 1} if straight >= swapped else {0: 1, 1: 0}
    else:
        chosen = {int(np.nanargmax(np.nan_to_num(change[:, 0], nan=-1.0))): 0}
    out = {}
    for axis, k in chosen.items():
        lo, hi = means[axis, k]
        if not (np.isfinite(lo) and np.isfinite(hi)):
            continue
        d = dims[k]
        out["xy"[axis]] = {"low": d.format(lo), "high": d.format(hi), "name": d.short}
    return out
