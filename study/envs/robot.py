"""Robot-arm tasks (Study 1): hand over a plate, place a cup, pour coffee, with a seated user.

A trajectory is a float array (T, 6) of xArm6 joint positions in rad (T = N_STEPS for every demo;
decoded or imported paths may have any T >= 2). The style is how far the end effector keeps from
the user: `measure_style` = the smallest distance, in cm, between the user's axis (a vertical
segment through the seated torso and head) and the flange path, computed by forward kinematics on
the joint path densified by linear joint interpolation (what the arm executes between waypoints).
See docs/robot.md for the scene, the task geometry and what the seed varies.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from study.envs import robot_geometry as geo
from study.envs.robot_scene import (
    HOME_Q,
    JOINT_LOWER,
    JOINT_UPPER,
    N_JOINTS,
    SCENE_LOCK,
    get_scene,
    quat_from_rpy,
)

TASKS: tuple[str, ...] = tuple(geo.TASK_SPECS)  # the tasks are defined once, with their geometry
TASK_OBJECTS = {name: spec.obj for name, spec in geo.TASK_SPECS.items()}  # the carried object
N_STEPS = 20  # waypoints per generated demo (the reference arm data used 20 steps x 6 joints)
SUBSTEPS = 4  # joint-space interpolation points per waypoint interval when measuring the style
IK_POSITION_TOL_M = 0.01  # a waypoint the IK misses by more than this is unreachable
IK_ORIENTATION_TOL_RAD = 0.1
STYLE_TOL_CM = 1.0  # realized style of a generated demo is within this of the commanded one
MAX_JOINT_STEP_RAD = 0.8  # larger jumps between consecutive waypoints are refused (not smooth)
CLEARANCE_M = 0.01  # generated paths keep at least this from the table and the user
SELF_CLEARANCE_M = 0.01  # non-adjacent arm links keep at least this from each other
# The carried object's proxy must not touch the table (margin 0: place_cup sets the cup down, its
# base 0.5 cm above the table top at the goal).
OBJECT_TABLE_CLEARANCE_M = 0.0
# The carried object against the user is checked (margin 0) and reported by `path_collisions` and
# the backend, but NOT enforced by the demonstrator: the existing demos at the closest styles carry
# the kettle (pour_coffee, 20-21 cm: up to 1.8 cm deep) and the plate (handover_plate, 20 cm, some
# seeds: touching) into the user's torso, every participant's closest Pour Coffee demo included.
# Enforcing it needs a task-design decision (style range or object geometry); see docs/robot.md.
OBJECT_USER_CLEARANCE_M = 0.0
ENFORCE_OBJECT_USER_CLEARANCE = False
_LIMIT_SLACK = 1e-6


def task_spec(task: str) -> geo.TaskSpec:
    """The geometry of robot task `task` (ValueError naming the known tasks)."""
    if task not in geo.TASK_SPECS:
        raise ValueError(f"unknown robot task {task!r}; expected one of {', '.join(TASKS)}")
    return geo.TASK_SPECS[task]


def style_range(task: str) -> tuple[float, float]:
    """(min_cm, max_cm) of the styles `generate_demo` supports in `task` (the same in every task)."""
    task_spec(task)
    return geo.STYLE_RANGE_CM


def goal_position_cm(task: str) -> np.ndarray:
    """The task goal (flange position) in cm, world frame (origin at the arm's base)."""
    return np.asarray(task_spec(task).goal) * 100.0


def as_joint_path(joint_path, name: str = "joint_path") -> np.ndarray:
    """Validate a joint path: (T >= 2, 6), finite, within the joint limits; returns float64."""
    q = np.asarray(joint_path, dtype=float)
    if q.ndim != 2 or q.shape[1] != N_JOINTS or q.shape[0] < 2:
        raise ValueError(f"{name} must have shape (T >= 2, {N_JOINTS}); got {q.shape}")
    bad = ~np.isfinite(q)
    if bad.any():
        row = int(np.argwhere(bad)[0][0])
        raise ValueError(f"{name} has a non-finite value in row {row}")
    out = (q < JOINT_LOWER - _LIMIT_SLACK) | (q > JOINT_UPPER + _LIMIT_SLACK)
    if out.any():
        row, col = (int(v) for v in np.argwhere(out)[0])
        raise ValueError(
            f"{name} row {row}: joint{col + 1} = {q[row, col]:.3f} rad is outside its limits "
            f"[{JOINT_LOWER[col]:.3f}, {JOINT_UPPER[col]:.3f}]"
        )
    return q


def clip_to_limits(joint_path) -> np.ndarray:
    """A (T, 6) path with every joint clipped into its limits (e.g. for a decoder's output)."""
    return np.clip(np.asarray(joint_path, dtype=float), JOINT_LOWER, JOINT_UPPER)


def densify(joint_path: np.ndarray, substeps: int = SUBSTEPS) -> np.ndarray:
    """Linear joint interpolation with `substeps` points per interval (keeps every waypoint)."""
    q = np.asarray(joint_path, dtype=float)
    frac = np.arange(substeps) / substeps
    inner = q[:-1, None, :] + frac[None, :, None] * (q[1:] - q[:-1])[:, None, :]
    return np.vstack([inner.reshape(-1, q.shape[1]), q[-1:]])


def ee_path_cm(joint_path) -> np.ndarray:
    """Flange positions (T, 3) in cm for a joint path (T, 6) in rad."""
    q = as_joint_path(joint_path)
    with SCENE_LOCK:
        return get_scene().fk(q) * 100.0


def _style_m(q: np.ndarray) -> float:
    return float(geo.distance_to_user(get_scene().fk(densify(q))).min())


def measure_style(joint_path, task: str) -> float:
    """Smallest distance (cm) between the user's axis and the densified flange path."""
    task_spec(task)
    q = as_joint_path(joint_path)
    with SCENE_LOCK:
        return _style_m(q) * 100.0


def task_error(joint_path, task: str) -> float:
    """Distance (cm) of the final flange position from the task goal."""
    spec = task_spec(task)
    q = as_joint_path(joint_path)
    with SCENE_LOCK:
        end = get_scene().fk(q[-1:])[0]
    return float(np.linalg.norm(end - np.asarray(spec.goal)) * 100.0)


def shape_for_seed(seed: int) -> geo.PathShape:
    """What the seed varies: seed 0 is the canonical demo; any other seed draws a human-like
    variation (bulge peak position ±0.08 of the path, vertical bump ±2.5 cm, speed-profile warp
    ±12 %) from numpy's default_rng(seed). The commanded style is still met within 1 cm."""
    if seed == 0:
        return geo.PathShape()
    rng = np.random.default_rng(seed)
    return geo.PathShape(
        peak=0.5 + float(rng.uniform(-0.08, 0.08)),
        lift=float(np.clip(rng.normal(0.0, 0.012), -0.025, 0.025)),
        time_warp=float(np.clip(np.exp(rng.normal(0.0, 0.06)), 0.88, 1.12)),
    )


def _orientation_error(quat_a, quat_b) -> float:
    dot = abs(float(np.dot(quat_a, quat_b)))
    return 2.0 * float(np.arccos(min(1.0, dot)))


def _solve_waypoint(task: str, k: int, point, quat, seed_q: np.ndarray) -> np.ndarray:
    """IK for one waypoint (two bounded passes), verified by FK; ValueError when unreachable."""
    scene = get_scene()
    q = scene.ik(point, quat, seed_q)
    scene.set_q(q)
    pos, orn = scene.ee_pose()
    if np.linalg.norm(pos - point) > 1e-3:
        q = scene.ik(point, quat, q)
        scene.set_q(q)
        pos, orn = scene.ee_pose()
    miss = float(np.linalg.norm(pos - point))
    if miss > IK_POSITION_TOL_M or _orientation_error(orn, quat) > IK_ORIENTATION_TOL_RAD:
        raise ValueError(
            f"task {task!r}: waypoint {k} at {np.round(np.asarray(point) * 100, 1).tolist()} cm is "
            f"unreachable (IK misses it by {miss * 100:.1f} cm)"
        )
    out = np.flatnonzero((q < JOINT_LOWER) | (q > JOINT_UPPER))
    if out.size:
        j = int(out[0])
        raise ValueError(
            f"task {task!r}: waypoint {k} needs joint{j + 1} = {q[j]:.3f} rad, outside its limits "
            f"[{JOINT_LOWER[j]:.3f}, {JOINT_UPPER[j]:.3f}]"
        )
    return q


@lru_cache(maxsize=None)
def _start_q(task: str) -> tuple[float, ...]:
    """The fixed start pose (after the grasp) of a task: IK of its start from HOME_Q."""
    spec = task_spec(task)
    with SCENE_LOCK:
        quat = quat_from_rpy(spec.tool_rpy)
        return tuple(_solve_waypoint(task, 0, np.asarray(spec.start), quat, HOME_Q))


def start_pose(task: str) -> np.ndarray:
    """Joint positions (rad) of the task's fixed start pose."""
    return np.array(_start_q(task))


def _ik_path(task: str, points: np.ndarray, quat) -> np.ndarray:
    """Joint path through Cartesian `points`, each IK seeded from the previous waypoint."""
    q = [start_pose(task)]
    for k in range(1, len(points)):
        q.append(_solve_waypoint(task, k, points[k], quat, q[-1]))
    return np.array(q)


def _arm_message(task: str, h, k: float) -> str:
    return (f"task {task!r}: the arm (link {h.link}) comes within {h.distance * 100:.1f} cm of the "
            f"{h.obstacle} at waypoint {k:.1f}")


def _collisions_at(task: str, obj: str, k: float, qk: np.ndarray, enforced: bool) -> list[str]:
    """Messages for the self-collision and carried-object problems at path point `k` (the
    arm-vs-table/user check is separate). `enforced`: only what the demonstrator refuses."""
    scene = get_scene()
    found = [
        f"task {task!r}: the arm's {c.names} come within {c.distance * 100:.1f} cm of each other "
        f"(self-collision, margin {SELF_CLEARANCE_M * 100:g} cm) at waypoint {k:.1f}"
        for c in scene.self_contacts(qk, SELF_CLEARANCE_M)
    ]
    margin = max(OBJECT_TABLE_CLEARANCE_M, OBJECT_USER_CLEARANCE_M)
    for c in scene.object_contacts(obj, qk, margin):
        limit = OBJECT_TABLE_CLEARANCE_M if c.obstacle == "table" else OBJECT_USER_CLEARANCE_M
        if c.distance > limit or (enforced and c.obstacle == "user"
                                  and not ENFORCE_OBJECT_USER_CLEARANCE):
            continue
        found.append(
            f"task {task!r}: the carried {obj} comes within {c.distance * 100:.1f} cm of the "
            f"{c.obstacle} (margin {limit * 100:g} cm) at waypoint {k:.1f}"
        )
    return found


def path_collisions(joint_path, task: str) -> list[str]:
    """Every collision problem of a joint path in `task`, one message per (problem, path point):
    arm links vs the table/user (CLEARANCE_M), non-adjacent arm links vs each other
    (SELF_CLEARANCE_M), the carried object's proxy vs the table and the user (margin 0). Checked at
    the waypoints and halfway between them ("waypoint 3.5"). Empty: the path is clear."""
    spec = task_spec(task)
    q = as_joint_path(joint_path)
    out: list[str] = []
    with SCENE_LOCK:
        scene = get_scene()
        for k, qk in enumerate(densify(q, 2)):
            out += [_arm_message(task, h, k / 2) for h in scene.contacts(qk, CLEARANCE_M)]
            out += _collisions_at(task, spec.obj, k / 2, qk, enforced=False)
    return out


def _check_feasible(task: str, q: np.ndarray) -> None:
    """Refuse jumpy paths, paths that come within CLEARANCE_M of the table or the user, paths
    whose non-adjacent links come within SELF_CLEARANCE_M of each other and paths that put the
    carried object into the table (or into the user, when ENFORCE_OBJECT_USER_CLEARANCE)."""
    step = np.abs(np.diff(q, axis=0)).max(axis=1)
    if step.max() > MAX_JOINT_STEP_RAD:
        k = int(step.argmax())
        raise ValueError(
            f"task {task!r}: joints jump {step[k]:.2f} rad between waypoints {k} and {k + 1}"
        )
    scene = get_scene()
    obj = task_spec(task).obj
    for k, qk in enumerate(densify(q, 2)):
        hits = scene.contacts(qk, CLEARANCE_M)
        if hits:
            raise ValueError(_arm_message(task, hits[0], k / 2))
        problems = _collisions_at(task, obj, k / 2, qk, enforced=True)
        if problems:
            raise ValueError(problems[0])


@lru_cache(maxsize=512)
def _demo(task: str, style_cm: float, seed: int) -> np.ndarray:
    spec = task_spec(task)
    shape = shape_for_seed(seed)
    s = geo.progress(N_STEPS, shape)
    target = style_cm / 100.0
    with SCENE_LOCK:
        quat = quat_from_rpy(spec.tool_rpy)
        design = target
        for _ in range(4):  # correct the Cartesian design by the style the joints realize
            bulge = geo.solve_bulge(spec, design, shape)
            q = _ik_path(task, geo.cartesian_path(spec, bulge, s, shape), quat)
            error = _style_m(q) - target
            if abs(error) < 0.001:
                break
            design -= error
        if abs(error) * 100 > STYLE_TOL_CM:
            raise ValueError(
                f"task {task!r}: could not realize {style_cm:.1f} cm (got {style_cm + error * 100:.1f})"
            )
        _check_feasible(task, q)
    q.setflags(write=False)
    return q


def generate_demo(task: str, style_cm: float, seed: int = 0) -> np.ndarray:
    """Scripted demonstration: joint path (N_STEPS, 6) in rad from the task start to its goal.

    The flange path is the start→goal chord bent away from the user (and a little up) until its
    smallest distance from the user equals `style_cm` (within STYLE_TOL_CM); IK per waypoint,
    seeded from the previous one, FK-verified; collision-checked. Same arguments -> identical
    array. Raises ValueError for an unknown task, a style outside `style_range(task)` or a path
    that cannot be realized.
    """
    spec = task_spec(task)
    lo, hi = style_range(task)
    style = float(style_cm)
    if not np.isfinite(style) or not lo - 1e-9 <= style <= hi + 1e-9:
        raise ValueError(
            f"style {style_cm} cm is outside the supported range [{lo:g}, {hi:g}] cm "
            f"for task {spec.name!r}"
        )
    if int(seed) != seed:
        raise ValueError(f"seed must be an integer, got {seed!r}")
    return _demo(task, min(max(style, lo), hi), int(seed)).copy()


def render_path(joint_path, task: str, fmt: str = "gif", **kwargs) -> bytes:
    """Headless preview of a joint path (see study.envs.robot_render.render_path)."""
    from study.envs.robot_render import render_path as _render

    return _render(joint_path, task, fmt=fmt, **kwargs)
