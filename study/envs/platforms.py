"""Robot platforms (paper §5): three robots move a cereal box from one bin to another.

The three tasks are three robots of robosuite 1.5.2 (MuJoCo 3.3.x, headless): ``kuka`` (IIWA,
7 arm joints + Robotiq 140 gripper, 6 joints), ``panda`` (7 + 2) and ``ur5`` (UR5e, 6 + Robotiq
85 gripper, 6). Each runs robosuite's ``PickPlaceCereal`` with a scripted demonstrator
(approach, grasp, lift, carry, lower while turning, release, retreat) at 20 Hz: Panda and UR5
through robosuite's OSC_POSE controller, the Kuka in joint space (see ``JOINT_CONTROLLED``).
docs/platforms.md has the numbers behind the ranges and controller choices.

Style θ = (θ1, θ2, θ3): θ1 the box's yaw at release (deg, relative to the grasp), θ2 the x
position (m, world frame) and θ3 the height (m, world frame) at which the gripper releases the
box above the cereal compartment of the target bin (bin2). A state is the arm's joint positions (rad) followed by the
gripper's joint positions, zero-padded to ``STATE_WIDTH`` = 13; a trajectory has ``N_STEPS``
states (every ``RECORD_EVERY``-th control step).

`measure_style` recovers θ from the states alone: the release step is the last step at which the
gripper is still closed on the box (its first joint past half-way between open and holding), and
θ is the end effector's yaw, x and z there by forward kinematics (MuJoCo, the robot's own model).
A generated demo is verified before it is kept: the box ends inside that compartment, it was released with
its yaw within ``YAW_TOL_DEG`` of θ1 (the box's own pose in the simulator), and the style measured
from the recorded states is within ``STYLE_TOL`` of the commanded one; otherwise
`DemoFailure` is raised (the data-set builder retries it with a new seed).
"""

from __future__ import annotations

import contextlib
import io
import logging
import threading
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

ROBOTS = ("kuka", "panda", "ur5")
ROBOSUITE_NAMES = {"kuka": "IIWA", "panda": "Panda", "ur5": "UR5e"}
ARM_DOF = {"kuka": 7, "panda": 7, "ur5": 6}
GRIPPER_DOF = {"kuka": 6, "panda": 2, "ur5": 6}
STATE_WIDTH = 13
CONTROL_HZ = 20
RECORD_EVERY = 4  # one recorded state per 4 control steps (0.2 s)
STYLE_NAMES = ("box yaw", "target x", "target z")
STYLE_UNITS = ("deg", "m", "m")
YAW_RANGE_DEG = (-45.0, 45.0)
X_RANGE_M = (-0.035, 0.035)  # the cereal compartment of bin2 spans x in [-0.095, 0.1] m; a box
# turned 45 deg reaches 4.6 cm from its centre, the Robotiq fingers further: wider ranges touch the walls
Z_RANGE_M = (1.00, 1.10)  # bin2 is at z = 0.8 m; lower releases let the box touch its walls and turn
STYLE_LOW = (YAW_RANGE_DEG[0], X_RANGE_M[0], Z_RANGE_M[0])
STYLE_HIGH = (YAW_RANGE_DEG[1], X_RANGE_M[1], Z_RANGE_M[1])
TARGET_Y_M = 0.4025  # the centre line of bin2's cereal compartment (y in [0.28, 0.525] m)
STYLE_TOL = (5.0, 0.015, 0.015)  # same-style tolerance (deg, m, m); demos are verified against it
YAW_TOL_DEG = 8.0  # the box's own yaw at release vs θ1 (the grasp may let it turn a little)
COMPARTMENT_LOW = (-0.095, 0.28, 0.8)  # the cereal compartment of bin2 (robosuite's target), m
COMPARTMENT_HIGH = (0.1, 0.525, 0.92)
BOX_START = (0.1, -0.25, 0.9)  # the box's centre in bin1, upright, yaw 0 (plus seeded jitter)
START_JITTER_M = 0.015
GRASP_YAW_DEG = {"kuka": 90.0, "panda": 90.0, "ur5": 90.0}  # fingers close across the thin side
# The gripper's site this far below the box's top face at the grasp; the Kuka's Robotiq 140 grasps
# near the box's centre of mass, else the box swings about the finger pads (15 deg of yaw lost).
GRASP_DEPTH_M = {"kuka": 0.065, "panda": 0.035, "ur5": 0.035}
# robosuite's default OSC_POSE lets the Kuka's elbow swing through its null space while it holds
# the box (up to 6 cm at the gripper, kp 150 or 300): the Kuka is driven in joint space instead
# (JOINT_POSITION controller, each step's set point by damped least-squares IK on its model).
JOINT_CONTROLLED = ("kuka",)
JOINT_STEP_RAD = 0.05  # largest joint set-point step per control step
JOINT_KP = 300
AIM_ITERATIONS = 3  # release-pose corrections per demo (see generate_demo)
GAIN = 1.0  # outer loop: the controller is asked to move the whole remaining error each step
# Phases (control steps): to above the box, descend, close, lift, carry over bin2, lower to the
# release height while turning the box, settle, open, retreat.
PHASES = (("approach", 40), ("descend", 24), ("close", 16), ("lift", 20), ("carry", 60),
          ("lower", 24), ("settle", 32), ("open", 16), ("retreat", 12))
N_CONTROL = sum(n for _, n in PHASES)
N_STEPS = N_CONTROL // RECORD_EVERY
_LOCK = threading.RLock()


class DemoFailure(RuntimeError):
    """A scripted demo did not do its job (box dropped or outside bin2, style missed)."""


def _check_robot(robot: str) -> None:
    if robot not in ROBOTS:
        raise ValueError(f"unknown robot {robot!r}; expected one of {', '.join(ROBOTS)}")


def _quiet():
    return contextlib.redirect_stdout(io.StringIO())


@lru_cache(maxsize=None)
def _env(robot: str):
    """The robosuite PickPlaceCereal env of `robot` (built once per process)."""
    _check_robot(robot)
    logging.getLogger("robosuite_logs").setLevel(logging.ERROR)
    with _quiet():
        import robosuite as suite
        from robosuite.controllers import load_composite_controller_config

        config = load_composite_controller_config(robot=ROBOSUITE_NAMES[robot])
        if robot in JOINT_CONTROLLED:
            part = config["body_parts"]["right"]
            part.update(type="JOINT_POSITION", output_max=JOINT_STEP_RAD, output_min=-JOINT_STEP_RAD,
                        kp=JOINT_KP, damping_ratio=1.0, qpos_limits=None)
            for key in ("position_limits", "orientation_limits", "uncouple_pos_ori", "input_ref_frame"):
                part.pop(key, None)
        env = suite.make(
            "PickPlaceCereal", controller_configs=config, robots=ROBOSUITE_NAMES[robot], has_renderer=False,
            has_offscreen_renderer=False, use_camera_obs=False, control_freq=CONTROL_HZ,
            horizon=100000, ignore_done=True, initialization_noise=None, hard_reset=False,
        )
    return env


@dataclass(frozen=True)
class _Kinematics:
    model: object
    data: object
    qpos_addr: np.ndarray
    grip_addr: np.ndarray
    site: int


@lru_cache(maxsize=None)
def _kinematics(robot: str) -> _Kinematics:
    import mujoco

    env = _env(robot)
    r = env.robots[0]
    model = env.sim.model._model
    return _Kinematics(
        model, mujoco.MjData(model), np.asarray(r._ref_joint_pos_indexes),
        np.asarray(r._ref_gripper_joint_pos_indexes["right"]), int(r.eef_site_id["right"]),
    )


def ee_poses(robot: str, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics: (T, arm dof) joint positions (rad) -> positions (T, 3) m and
    rotation matrices (T, 3, 3) of the gripper's site, world frame."""
    import mujoco

    _check_robot(robot)
    q = np.asarray(joints, dtype=np.float64)
    with _LOCK:
        kin = _kinematics(robot)
        pos, rot = np.empty((len(q), 3)), np.empty((len(q), 3, 3))
        for t, qt in enumerate(q):
            kin.data.qpos[kin.qpos_addr] = qt
            mujoco.mj_kinematics(kin.model, kin.data)
            pos[t] = kin.data.site_xpos[kin.site]
            rot[t] = kin.data.site_xmat[kin.site].reshape(3, 3)
    return pos, rot


def _ik(kin: _Kinematics, q0: np.ndarray, pos: np.ndarray, rot: np.ndarray, iters: int = 8) -> np.ndarray:
    """Joint positions near `q0` putting the gripper site at `pos` with rotation `rot`
    (damped least squares on the robot's MuJoCo model)."""
    import mujoco

    q = q0.copy()
    m, d = kin.model, kin.data
    jac_p, jac_r = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    cols = np.asarray([m.jnt_dofadr[m.jnt_qposadr.tolist().index(a)] for a in kin.qpos_addr])
    with _LOCK:
        for _ in range(iters):
            d.qpos[kin.qpos_addr] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            cur_p = d.site_xpos[kin.site].copy()
            cur_r = d.site_xmat[kin.site].reshape(3, 3)
            err = np.concatenate([pos - cur_p, _axis_angle(rot @ cur_r.T)])
            if np.linalg.norm(err) < 1e-5:
                break
            mujoco.mj_jacSite(m, d, jac_p, jac_r, kin.site)
            jac = np.vstack([jac_p[:, cols], jac_r[:, cols]])
            q = q + jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(6), err)
    return q


def _yaw_deg(rot: np.ndarray) -> np.ndarray:
    return np.degrees(np.arctan2(rot[..., 1, 0], rot[..., 0, 0]))


def _wrap_deg(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


# First gripper joint (rad or m) with the gripper open and holding the box; measured on the demos.
GRIP_OPEN = {"kuka": 0.014, "panda": 0.04, "ur5": -0.027}
GRIP_HOLD = {"kuka": 0.456, "panda": 0.015, "ur5": 0.461}


def release_step(robot: str, states: np.ndarray) -> int | None:
    """Index of the last state at which the gripper still holds the box (None: it never does or
    never lets go)."""
    g = np.asarray(states)[:, ARM_DOF[robot]]
    closed = (g - GRIP_OPEN[robot]) / (GRIP_HOLD[robot] - GRIP_OPEN[robot]) >= 0.5
    if not closed.any():
        return None
    last = int(np.flatnonzero(closed)[-1])
    return last if last < len(g) - 1 else None


def measure_style(states: np.ndarray, robot: str) -> np.ndarray:
    """(T, 13) states of `robot` -> θ = (yaw deg, x m, z m) at the release step by FK; NaN when
    no release is found."""
    _check_robot(robot)
    s = np.asarray(states, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != STATE_WIDTH or len(s) < 2:
        raise ValueError(f"states must have shape (T >= 2, {STATE_WIDTH}); got {s.shape}")
    k = release_step(robot, s)
    if k is None or not np.all(np.isfinite(s[k])):
        return np.full(3, np.nan)
    pos, rot = ee_poses(robot, s[k:k + 1, :ARM_DOF[robot]])
    yaw = _wrap_deg(_yaw_deg(rot[0]) - GRASP_YAW_DEG[robot])
    return np.array([float(yaw), pos[0, 0], pos[0, 2]])


def _rotz(deg: float) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


_DOWN = np.diag([1.0, -1.0, -1.0])  # gripper pointing down, site x along world x


def _axis_angle(r: np.ndarray) -> np.ndarray:
    """Rotation vector of a rotation matrix (rad)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(r).as_rotvec()


@dataclass(frozen=True)
class PlatformDemo:
    """One verified demo: states (N_STEPS, 13); the commanded and measured style; the box's yaw at
    release (deg, simulator) and final position (m); the seed that produced it."""

    robot: str
    states: np.ndarray
    commanded: np.ndarray
    measured: np.ndarray
    box_yaw_at_release: float
    box_final: np.ndarray
    seed: int


def _box_yaw(env) -> float:
    from robosuite.utils import transform_utils as T

    q = env.sim.data.body_xquat[env.obj_body_id["Cereal"]]  # w, x, y, z
    return float(_yaw_deg(T.quat2mat(np.array([q[1], q[2], q[3], q[0]]))))


def _waypoints(robot: str, box: np.ndarray, style: np.ndarray, start: np.ndarray, start_yaw: float):
    """Per control step: target position, target yaw (deg), gripper command (+1 close)."""
    yaw_g = GRASP_YAW_DEG[robot]
    above = np.array([box[0], box[1], 1.07])
    grasp = np.array([box[0], box[1], box[2] + 0.075 - GRASP_DEPTH_M[robot]])
    lifted = np.array([box[0], box[1], 1.12])
    release = np.array([style[1], TARGET_Y_M, style[2]])
    over = np.array([style[1], TARGET_Y_M, lifted[2]])
    up = release + np.array([0.0, 0.0, 0.08])
    legs = {
        "approach": (start, above, start_yaw, yaw_g, -1.0),
        "descend": (above, grasp, yaw_g, yaw_g, -1.0),
        "close": (grasp, grasp, yaw_g, yaw_g, 1.0),
        "lift": (grasp, lifted, yaw_g, yaw_g, 1.0),
        "carry": (lifted, over, yaw_g, yaw_g, 1.0),
        "lower": (over, release, yaw_g, yaw_g + style[0], 1.0),
        "settle": (release, release, yaw_g + style[0], yaw_g + style[0], 1.0),
        "open": (release, release, yaw_g + style[0], yaw_g + style[0], -1.0),
        "retreat": (release, up, yaw_g + style[0], yaw_g + style[0], -1.0),
    }
    out = []
    for name, n in PHASES:
        p0, p1, y0, y1, grip = legs[name]
        for i in range(n):
            f = min(1.0, (i + 1) / max(1, int(n * 0.8)))  # reach the leg's end, then hold it
            f = 0.5 - 0.5 * np.cos(np.pi * f)
            out.append((p0 + f * (p1 - p0), y0 + f * (y1 - y0), grip, name))
    return out


def check_style(style) -> np.ndarray:
    """A commanded style as an array, ValueError outside the supported ranges."""
    s = np.asarray(style, dtype=np.float64)
    if s.shape != (3,) or not np.all(np.isfinite(s)):
        raise ValueError(f"style must be 3 finite numbers (deg, m, m); got {style!r}")
    for v, lo, hi, name, unit in zip(s, STYLE_LOW, STYLE_HIGH, STYLE_NAMES, STYLE_UNITS):
        if not lo - 1e-9 <= v <= hi + 1e-9:
            raise ValueError(f"{name} {v:g} {unit} is outside the supported range [{lo:g}, {hi:g}] {unit}")
    return s


def generate_demo(robot: str, style, seed: int = 0) -> PlatformDemo:
    """Scripted demo of `robot` with commanded style (yaw deg, x m, z m); call `verify` on it.

    The seed moves the box's start in bin1 by up to ±1.5 cm in x and y (numpy default_rng(seed));
    the same arguments give the same states. The controller leaves a steady offset at the release
    pose (up to ~3 cm in x on the Kuka), so the release pose aimed at is corrected by the measured
    miss and the demo re-run, at most `AIM_ITERATIONS` times. Raises ValueError for bad arguments.
    """
    _check_robot(robot)
    s = check_style(style)
    aim = s.copy()
    for _ in range(AIM_ITERATIONS):
        demo = _run_demo(robot, s, aim, int(seed))
        miss = demo.measured - s
        if not np.all(np.isfinite(miss)):
            break
        miss[0] = float(_wrap_deg(miss[0]))
        if np.all(np.abs(miss) <= np.asarray(STYLE_TOL) / 4):
            break
        aim = aim - miss
    return demo


def _run_demo(robot: str, s: np.ndarray, aim: np.ndarray, seed: int) -> PlatformDemo:
    """One simulated demo commanded `s`, releasing at the pose `aim` (yaw deg, x m, z m)."""
    rng = np.random.default_rng(seed)
    jitter = rng.uniform(-START_JITTER_M, START_JITTER_M, size=2)
    with _LOCK:
        env = _env(robot)
        with _quiet():
            env.reset()
        sim = env.sim
        box_start = np.array([BOX_START[0] + jitter[0], BOX_START[1] + jitter[1], BOX_START[2]])
        jname = next(o for o in env.objects if o.name == "Cereal").joints[0]
        sim.data.set_joint_qpos(jname, np.concatenate([box_start, [1.0, 0.0, 0.0, 0.0]]))
        sim.data.set_joint_qvel(jname, np.zeros(6))
        sim.forward()
        kin = _kinematics(robot)
        site = kin.site
        start_pos = sim.data.site_xpos[site].copy()
        start_rot = sim.data.site_xmat[site].reshape(3, 3).copy()
        start_yaw = float(_wrap_deg(_yaw_deg(start_rot)))
        plan = _waypoints(robot, box_start, aim, start_pos, start_yaw)
        states, box_yaw_release = [], None
        integral = np.zeros(3)  # removes the controller's steady offset under the box's weight
        for k, (target, yaw, grip, phase) in enumerate(plan):
            pos = sim.data.site_xpos[site]
            rot = sim.data.site_xmat[site].reshape(3, 3)
            r_target = _rotz(yaw) @ _DOWN
            if phase == "settle":  # the target is still: integrate (bounded) the offset away
                integral = np.clip(integral + 0.15 * (target - pos), -0.03, 0.03)
            if robot in JOINT_CONTROLLED:
                q = sim.data.qpos[kin.qpos_addr].copy()
                q_goal = _ik(kin, q, target + integral, r_target)
                arm = np.clip((q_goal - q) / JOINT_STEP_RAD, -1.0, 1.0)
            else:
                dpos = np.clip((target - pos + integral) / 0.05 * GAIN, -1.0, 1.0)
                drot = np.clip(_axis_angle(r_target @ rot.T) / 0.5 * GAIN, -1.0, 1.0)
                arm = np.concatenate([dpos, drot])
            action = np.concatenate([arm, [grip]])
            env.step(action)
            if phase == "settle":
                box_yaw_release = _box_yaw(env)
            if (k + 1) % RECORD_EVERY == 0:
                row = np.zeros(STATE_WIDTH)
                q = sim.data.qpos[kin.qpos_addr]
                g = sim.data.qpos[kin.grip_addr]
                row[: len(q)] = q
                row[len(q): len(q) + len(g)] = g
                states.append(row)
        for _ in range(30):  # let the box come to rest
            env.step(np.concatenate([np.zeros(env.action_dim - 1), [-1.0]]))
        box_final = sim.data.body_xpos[env.obj_body_id["Cereal"]].copy()
    states = np.asarray(states)
    measured = measure_style(states, robot)
    return PlatformDemo(robot, states, s, measured, float(_wrap_deg(box_yaw_release)), box_final, seed)


def verify(demo: PlatformDemo) -> None:
    """DemoFailure unless the box ended in bin2 and the style was realised within tolerance."""
    b = demo.box_final
    if not np.all((b > COMPARTMENT_LOW) & (b < COMPARTMENT_HIGH)):
        raise DemoFailure(
            f"{demo.robot}: the box ended at {np.round(b, 3).tolist()} m, outside bin2's cereal "
            f"compartment {list(COMPARTMENT_LOW)}..{list(COMPARTMENT_HIGH)}"
        )
    if not np.all(np.isfinite(demo.measured)):
        raise DemoFailure(f"{demo.robot}: no release found in the recorded gripper states")
    err = np.abs(demo.measured - demo.commanded)
    err[0] = abs(_wrap_deg(demo.measured[0] - demo.commanded[0]))
    if np.any(err > np.asarray(STYLE_TOL)):
        raise DemoFailure(
            f"{demo.robot}: measured style {np.round(demo.measured, 3).tolist()} misses the commanded "
            f"{np.round(demo.commanded, 3).tolist()} (tolerance {list(STYLE_TOL)})"
        )
    yaw_err = abs(float(_wrap_deg(demo.box_yaw_at_release - demo.commanded[0])))
    if yaw_err > YAW_TOL_DEG:
        raise DemoFailure(
            f"{demo.robot}: the box's yaw at release is {demo.box_yaw_at_release:.1f} deg, "
            f"{yaw_err:.1f} deg from the commanded {demo.commanded[0]:.1f} (tolerance {YAW_TOL_DEG:g})"
        )
