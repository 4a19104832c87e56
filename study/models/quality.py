"""What a participant will meet: the decoded quality of a prepared study model, and its warnings.

The interface's square (driving) or slider (robot) is decoded on a grid through the same mapping
the app uses (`LoadedModel.to_latent`, the latent box of the labelled extremes) in every task, and
each trajectory is measured with the environment's own measure (`pecan.decoded`). The figures are
computed when a model is prepared, stored beside it, and shown in the experimenter console with a
warning when a model falls below the floors below, so no participant meets unnoticed a model that
sends one click to 6 ft in one task and 50 ft in the other.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from pecan.decoded import DecodedMetrics, decoded_metrics, per_point_measure
from study.engine.resources import LoadedModel

# "Same style" tolerance per domain (units of the style): the driving studies' success tolerance
# (±15 km/h, ±5 ft) and 2 cm for the robot's distance to the user.
QUALITY_TOLERANCE = {"driving": (15.0, 5.0), "robot": (2.0,)}
GRID_POINTS = {"driving": 9, "robot": 17}
# The floors a model should reach before a participant meets it (issue targets).
MIN_AGREEMENT = 0.9
MAX_OUT_OF_RANGE = 0.0
MIN_MONOTONICITY = 0.9


def decoded_quality(loaded: LoadedModel, tasks: tuple[str, ...], measure_one: Callable[[np.ndarray, str], Any],
                    low: tuple[float, ...], high: tuple[float, ...], domain: str) -> DecodedMetrics:
    """Decoded metrics of one prepared model: `measure_one(states, task name)` gives the style
    (a number or a tuple) of one decoded trajectory; low/high the demonstrated range."""
    n_styles = len(low)

    def decode(u: np.ndarray) -> np.ndarray:
        per_point = [loaded.decode_all(row, tasks) for row in u]
        return np.stack([np.stack([p[t] for t in tasks]) for p in per_point])

    measure = per_point_measure(lambda states, k: measure_one(states, tasks[k]), n_styles)
    return decoded_metrics(decode, measure, len(tasks), low, high, QUALITY_TOLERANCE[domain],
                           style_dim=n_styles, points_per_dim=GRID_POINTS[domain])


def quality_summary(m: DecodedMetrics) -> dict[str, Any]:
    """JSON-able figures for a sidecar, with the warnings the console shows."""
    return {
        "agreement": m.agreement, "out_of_range": m.out_of_range,
        "monotonicity": list(m.monotonicity), "coverage": list(m.coverage),
        "spread_median": list(m.spread_median), "spread_p90": list(m.spread_p90),
        "n_points": m.n_points, "n_missing": m.n_missing, "warnings": quality_warnings(m),
    }


def quality_warnings(m: DecodedMetrics) -> list[str]:
    """Plain-language warnings for an experimenter when a model is below the floors."""
    out = []
    if m.agreement < MIN_AGREEMENT:
        out.append(f"only {m.agreement:.0%} of the interface's points give the same style in every task "
                   f"(floor {MIN_AGREEMENT:.0%})")
    if m.out_of_range > MAX_OUT_OF_RANGE:
        out.append(f"{m.out_of_range:.0%} of decoded styles lie outside the demonstrated range by more than "
                   "the tolerance")
    if min(m.monotonicity) < MIN_MONOTONICITY:
        out.append(f"in some task the style changes non-monotonically across the interface "
                   f"(monotonicity {min(m.monotonicity):.2f}, floor {MIN_MONOTONICITY})")
    if m.n_missing:
        out.append(f"{m.n_missing} decoded trajectories could not be measured")
    return out
