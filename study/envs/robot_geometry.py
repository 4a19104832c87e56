"""Robot-arm task geometry as plain data and numpy (no pybullet): user, tasks, path shapes, distances.

World frame (metres inside this module; the public API reports cm): origin at the arm's base on the
table top, +x from the arm towards the seated user, +z up, table top at z = 0. The user is modelled
as a vertical segment (the axis of the seated torso and head); the style of a path is its smallest
distance from that segment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# --- the seated user -------------------------------------------------------------------------
USER_XY = (0.58, 0.0)  # m, the user's torso/head axis, across the table from the arm
USER_Z_RANGE = (-0.30, 0.55)  # m, seat (below the table top) to the top of the head
USER_BODY_RADIUS = 0.12  # m, torso capsule radius (drawn and collision-checked)
USER_HEAD_RADIUS = 0.10  # m

# --- the table (a box whose top face is z = 0) -------------------------------------------------
TABLE_X_RANGE = (-0.30, 0.46)  # m
TABLE_Y_RANGE = (-0.70, 0.70)  # m
TABLE_THICKNESS = 0.04  # m

# --- shared style range (cm): the same in every task so one slider value means one distance ----
STYLE_RANGE_CM = (20.0, 40.0)
# The bulge profile sin(pi s)**BULGE_FLATNESS (< 1: the path leaves the chord early and keeps its
# distance, which the wide styles need near the goal) rises BULGE_LIFT m per m of sideways bulge:
# wide detours also go up a little, where the arm reaches closer to its own base.
BULGE_FLATNESS = 0.7
BULGE_LIFT = 0.5


@dataclass(frozen=True)
class TaskSpec:
    """One task: the end-effector (flange) start after the grasp, the goal, and the tool attitude.

    Positions in m (world frame); `tool_rpy` in rad (roll, pitch, yaw of the flange, fixed over the
    path: the held object stays upright); `obj` names the object drawn in the gripper.
    """

    name: str
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    tool_rpy: tuple[float, float, float]
    obj: str


TASK_SPECS: dict[str, TaskSpec] = {
    # plate picked up at the arm's left, handed over at the user's right hand
    "handover_plate": TaskSpec(
        "handover_plate", (0.34, 0.42, 0.28), (0.42, -0.42, 0.30), (np.pi, 0.0, 0.0), "plate"
    ),
    # cup taken from the left, set down on the table on the user's right
    "place_cup": TaskSpec(
        "place_cup", (0.38, 0.40, 0.22), (0.37, -0.44, 0.12), (np.pi, 0.0, np.pi / 2), "cup"
    ),
    # kettle lifted at the left, held over the user's mug on their right
    "pour_coffee": TaskSpec(
        "pour_coffee", (0.30, 0.46, 0.22), (0.44, -0.40, 0.24), (np.pi, 0.0, -np.pi / 4), "kettle"
    ),
}


def distance_to_user(points: np.ndarray) -> np.ndarray:
    """Distance (m) of each point (n, 3) from the user's vertical axis segment."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    horizontal = np.hypot(pts[:, 0] - USER_XY[0], pts[:, 1] - USER_XY[1])
    lo, hi = USER_Z_RANGE
    vertical = np.maximum(0.0, np.maximum(lo - pts[:, 2], pts[:, 2] - hi))
    return np.hypot(horizontal, vertical)


def away_from_user(spec: TaskSpec) -> np.ndarray:
    """Horizontal unit vector perpendicular to the start→goal chord, pointing away from the user."""
    start, goal = np.asarray(spec.start), np.asarray(spec.goal)
    chord = goal[:2] - start[:2]
    normal = np.array([-chord[1], chord[0]]) / np.linalg.norm(chord)
    to_user = np.asarray(USER_XY) - start[:2]
    if normal @ to_user > 0:
        normal = -normal
    return np.array([normal[0], normal[1], 0.0])


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk progress s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ for τ in [0, 1] (bell-shaped speed)."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


@dataclass(frozen=True)
class PathShape:
    """Shape parameters of a demonstrator path besides the bulge size.

    `peak` (in (0, 1)) is the path progress where the bulge is largest, `lift` (m) a vertical
    bump with the same profile, `time_warp` (> 0) the exponent applied to normalized time before the
    minimum-jerk profile (1 = symmetric speed profile).
    """

    peak: float = 0.5
    lift: float = 0.0
    time_warp: float = 1.0


def bulge_profile(s: np.ndarray, peak: float) -> np.ndarray:
    """A bump w(s) in [0, 1], zero at s = 0 and s = 1, equal to 1 at s = peak."""
    k = np.log(0.5) / np.log(peak)
    return np.sin(np.pi * np.clip(s, 0.0, 1.0) ** k) ** BULGE_FLATNESS


def progress(n_steps: int, shape: PathShape) -> np.ndarray:
    """Path progress s at `n_steps` equally spaced times (a warped minimum-jerk profile)."""
    tau = np.linspace(0.0, 1.0, n_steps) ** shape.time_warp
    return min_jerk(tau)


def cartesian_path(spec: TaskSpec, bulge: float, s: np.ndarray, shape: PathShape) -> np.ndarray:
    """End-effector positions (len(s), 3) in m: the chord plus `bulge` m away from the user."""
    start, goal = np.asarray(spec.start), np.asarray(spec.goal)
    w = bulge_profile(s, shape.peak)[:, None]
    line = start + s[:, None] * (goal - start)
    up = np.array([0.0, 0.0, BULGE_LIFT * bulge + shape.lift])
    return line + w * (bulge * away_from_user(spec) + up)


def solve_bulge(
    spec: TaskSpec, target_m: float, shape: PathShape, lo: float = -0.10, hi: float = 0.40
) -> float:
    """Bulge (m) whose dense Cartesian path keeps `target_m` from the user, by bisection.

    The path's smallest distance from the user grows monotonically with the bulge. Raises
    ValueError when the target is outside what bulges in [lo, hi] give.
    """
    s = np.linspace(0.0, 1.0, 401)

    def style(b: float) -> float:
        return float(distance_to_user(cartesian_path(spec, b, s, shape)).min())

    f_lo, f_hi = style(lo), style(hi)
    if not f_lo <= target_m <= f_hi:
        raise ValueError(
            f"task {spec.name!r}: a distance of {target_m * 100:.1f} cm cannot be shaped "
            f"(paths give {f_lo * 100:.1f}–{f_hi * 100:.1f} cm)"
        )
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if style(mid) < target_m:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-5:
            break
    return 0.5 * (lo + hi)
