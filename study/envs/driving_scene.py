"""Fixed geometry, timing and units of the two driving tasks, and validation of state arrays.

Coordinates are metres in a right-handed world frame (x east, y north). A state row is
``[x_auto, y_auto, x_other, y_other]``: the centres of the autonomous ("auto") car and of the other
car. Both cars are highway-env's default vehicle, ``CAR_LENGTH_M`` x ``CAR_WIDTH_M``; their headings
are fixed by the task (``HEADINGS_RAD``), so a car's rectangle follows from its centre alone.

* ``highway``: one straight two-lane road along +x. Both cars drive along +x in the right lane
  (y = 0); the other car leads at a constant ``LEAD_SPEED_KMH``.
* ``intersection``: a four-way crossing of two two-way roads. The auto car drives north (+y) in the
  lane x = 0, the crossing car drives east (+x) in the lane y = 0; their paths cross at (0, 0).
"""

from __future__ import annotations

import numpy as np

TASKS: tuple[str, ...] = ("highway", "intersection")
SPEED_RANGE_KMH: tuple[float, float] = (40.0, 100.0)
GAP_RANGE_FT: tuple[float, float] = (10.0, 30.0)

KMH_TO_MS = 1.0 / 3.6
FT_TO_M = 0.3048

CAR_LENGTH_M = 5.0  # highway_env Vehicle.LENGTH
CAR_WIDTH_M = 2.0  # highway_env Vehicle.WIDTH
LANE_WIDTH_M = 4.0  # highway_env StraightLane.DEFAULT_WIDTH

DT_S = 0.2  # recorded time step
N_STEPS = 225  # recorded states per trajectory (t = 0 ... 44.8 s)
DURATION_S = DT_S * (N_STEPS - 1)

# Heading (rad, from +x) of [auto car, other car] per task; fixed, so measurement needs no heading.
HEADINGS_RAD: dict[str, tuple[float, float]] = {
    "highway": (0.0, 0.0),
    "intersection": (np.pi / 2, 0.0),
}

# Plausibility bound of measure_style / render_trajectory: no car moves faster than this in a step.
MAX_PLAUSIBLE_SPEED_KMH = 200.0
# ... and no position lies farther than this from the scene's origin (the drives span < 1 km).
MAX_ABS_POSITION_M = 10_000.0


def check_task(task: object) -> str:
    """Return ``task`` if it names a driving task, else raise ``ValueError`` listing the tasks."""
    if not isinstance(task, str) or task not in TASKS:
        raise ValueError(f"unknown driving task {task!r}; expected one of {list(TASKS)}")
    return task


def check_dt(dt: object) -> float:
    """Return the time step in seconds as a float; it must be finite and positive."""
    try:
        value = float(dt)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"dt must be a number of seconds, got {dt!r}") from None
    if not np.isfinite(value) or value <= 0.0:
        raise ValueError(f"dt must be a finite positive number of seconds, got {dt!r}")
    return value


def check_states(states: object, dt: float) -> np.ndarray:
    """Validate a driving trajectory and return it as a float64 (T, 4) array.

    Refuses (``ValueError``): non-numeric data, a shape other than (T, 4) with T >= 2, NaN or
    infinite values, and a step in which either car moves faster than
    ``MAX_PLAUSIBLE_SPEED_KMH`` (the message names the step and the car), and positions farther
    than ``MAX_ABS_POSITION_M`` from the origin (e.g. un-normalised model output).
    """
    try:
        arr = np.asarray(states, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError("driving states must be a numeric array of shape (T, 4)") from None
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(
            f"driving states must have shape (T, 4) = [x_auto, y_auto, x_other, y_other] per step, "
            f"got shape {arr.shape}"
        )
    if arr.shape[0] < 2:
        raise ValueError(f"driving states need at least 2 steps, got {arr.shape[0]}")
    bad = ~np.isfinite(arr)
    if bad.any():
        step, col = np.argwhere(bad)[0]
        raise ValueError(f"driving states contain NaN or inf (first at step {step}, column {col})")
    far = np.abs(arr) > MAX_ABS_POSITION_M
    if far.any():
        step, col = np.argwhere(far)[0]
        raise ValueError(
            f"driving states lie implausibly far from the scene (|{arr[step, col]:.3g}| m > "
            f"{MAX_ABS_POSITION_M:.0f} m at step {step}, column {col})"
        )
    limit_m = MAX_PLAUSIBLE_SPEED_KMH * KMH_TO_MS * dt
    for car, cols in (("auto", slice(0, 2)), ("other", slice(2, 4))):
        jumps = np.linalg.norm(np.diff(arr[:, cols], axis=0), axis=1)
        worst = int(np.argmax(jumps))
        if jumps[worst] > limit_m:
            speed = jumps[worst] / dt / KMH_TO_MS
            raise ValueError(
                f"implausible jump of the {car} car between steps {worst} and {worst + 1}: "
                f"{jumps[worst]:.1f} m in {dt:g} s ({speed:.0f} km/h > "
                f"{MAX_PLAUSIBLE_SPEED_KMH:.0f} km/h)"
            )
    return arr


def check_style(speed_kmh: object, gap_ft: object) -> tuple[float, float]:
    """Return the style as floats; refuse values outside the supported ranges, naming them."""
    out = []
    for name, value, (lo, hi), unit in (
        ("speed", speed_kmh, SPEED_RANGE_KMH, "km/h"),
        ("gap", gap_ft, GAP_RANGE_FT, "ft"),
    ):
        try:
            v = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a number of {unit}, got {value!r}") from None
        if not (lo <= v <= hi):  # also refuses NaN
            raise ValueError(f"{name} {value!r} {unit} is outside the supported range {lo:g}-{hi:g} {unit}")
        out.append(v)
    return out[0], out[1]


def car_boxes(centres: np.ndarray, heading_rad: float) -> np.ndarray:
    """Axis-aligned boxes ``[xmin, ymin, xmax, ymax]`` (m) of cars at ``centres`` (..., 2).

    Headings are multiples of 90 degrees in both tasks, so a car's rectangle is axis-aligned.
    """
    along_x = abs(np.cos(heading_rad)) > 0.5
    half = np.array([CAR_LENGTH_M, CAR_WIDTH_M] if along_x else [CAR_WIDTH_M, CAR_LENGTH_M]) / 2
    return np.concatenate([centres - half, centres + half], axis=-1)


def bumper_distance_m(states: np.ndarray, task: str) -> np.ndarray:
    """Bumper-to-bumper distance (m) per step: the Euclidean distance between the nearest points of
    the two cars' rectangles (0 when they overlap).

    On the highway (same lane) this is the gap from the auto car's front bumper to the lead car's
    rear bumper; at the intersection, while the crossing car is in front of the waiting auto car, it
    is the gap from the auto car's front bumper to the crossing car's near side.
    """
    h_auto, h_other = HEADINGS_RAD[task]
    a = car_boxes(states[:, 0:2], h_auto)
    o = car_boxes(states[:, 2:4], h_other)
    dx = np.maximum(0.0, np.maximum(o[:, 0] - a[:, 2], a[:, 0] - o[:, 2]))
    dy = np.maximum(0.0, np.maximum(o[:, 1] - a[:, 3], a[:, 1] - o[:, 3]))
    return np.hypot(dx, dy)
