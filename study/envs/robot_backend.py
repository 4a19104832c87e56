"""Executing a joint path "on the robot": the backend interface and a simulated arm.

Contract for any backend (a real-arm driver implements the same): `execute(joint_path, task)`
receives a validated (T, 6) joint path in rad whose first row is the pose the arm holds after the
grasp, plays it over the backend's duration (waypoints equally spaced in time, linear joint
interpolation in between), and returns what actually happened: the executed joint positions
sampled at the waypoint times (the last row after settling), the style and the task error measured
on them with `study.envs.robot` (cm). It must return or raise within its timeout; it raises
ValueError for a path it refuses and TimeoutError when the arm does not finish in time.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from study.envs import robot
from study.envs.robot_scene import ARM_JOINTS, JOINT_EFFORT, JOINT_MAX_VELOCITY, SCENE_LOCK, get_scene


@dataclass(frozen=True)
class ExecutionResult:
    """What an execution did: joints (T, 6) rad at the waypoint times, style and task error (cm).

    `max_tracking_error_rad` is the largest |executed − commanded| joint difference at the sampled
    times; `contacts` names what touched, if anything: "table" / "user" (an arm link touched it),
    "self" (two non-adjacent arm links touched), "<object>-table" / "<object>-user" (the carried
    object's proxy touched it). `contact_details` says, for each link / link pair / object and
    obstacle, where it first happened, e.g. "link2-link5 (self-collision) at waypoint 7.3".
    """

    executed_path: np.ndarray
    style_cm: float
    task_error_cm: float
    max_tracking_error_rad: float = float("nan")
    contacts: tuple[str, ...] = field(default=())
    contact_details: tuple[str, ...] = field(default=())


@runtime_checkable
class RobotBackend(Protocol):
    """Anything that can play a joint path in a task and report what happened."""

    def execute(self, joint_path: np.ndarray, task: str) -> ExecutionResult:
        """Play `joint_path` (T, 6) rad in `task`; see the module docstring for the contract."""
        ...


class SimulatedRobotBackend:
    """Plays a path in pybullet with POSITION_CONTROL motors (gravity on, effort and velocity
    limits of the xArm6) and `stepSimulation`, then measures the executed path.

    `duration_s` is the time from the first to the last waypoint, `settle_s` the extra time held
    at the last waypoint, `sim_hz` the physics rate; `timeout_s` bounds the wall-clock time of one
    execution. The simulated arm starts exactly at the path's first row.
    """

    def __init__(self, duration_s: float = 6.0, settle_s: float = 0.5, sim_hz: int = 240,
                 timeout_s: float = 20.0, position_gain: float = 0.3) -> None:
        if not (duration_s > 0 and settle_s >= 0 and sim_hz >= 30 and timeout_s > 0):
            raise ValueError("duration_s and timeout_s must be > 0, settle_s >= 0, sim_hz >= 30")
        self.duration_s = float(duration_s)
        self.settle_s = float(settle_s)
        self.sim_hz = int(sim_hz)
        self.timeout_s = float(timeout_s)
        self.position_gain = float(position_gain)

    def _command(self, scene, target: np.ndarray) -> None:
        p = scene.p
        for i, j in enumerate(ARM_JOINTS):
            p.setJointMotorControl2(
                scene.arm, j, p.POSITION_CONTROL, targetPosition=float(target[i]),
                force=float(JOINT_EFFORT[i]), maxVelocity=JOINT_MAX_VELOCITY,
                positionGain=self.position_gain, physicsClientId=scene.client,
            )

    def execute(self, joint_path: np.ndarray, task: str) -> ExecutionResult:
        """Play the path and measure it (see the class docstring); bounded steps and wall time."""
        robot.style_range(task)  # validates the task name
        plan = robot.as_joint_path(joint_path)
        per_interval = max(1, round(self.duration_s / (len(plan) - 1) * self.sim_hz))
        settle_steps = round(self.settle_s * self.sim_hz)
        deadline = time.monotonic() + self.timeout_s
        touched: set[str] = set()
        details: dict[tuple, str] = {}  # first occurrence of each (what, obstacle)
        obj = robot.TASK_OBJECTS[task]
        last = len(plan) - 1
        with SCENE_LOCK:
            scene = get_scene()
            p, cid = scene.p, scene.client
            p.setTimeStep(1.0 / self.sim_hz, physicsClientId=cid)
            scene.set_q(plan[0])
            executed = [scene.get_q()]
            obstacles = {scene.table: "table", scene.user: "user"}

            def step(target: np.ndarray, k: int) -> None:
                self._command(scene, target)
                p.stepSimulation(physicsClientId=cid)
                if k % 8 == 0:
                    at = f"at waypoint {min((k + 1) / per_interval, last):.1f}"
                    for body, name in obstacles.items():
                        hits = p.getContactPoints(scene.arm, body, physicsClientId=cid)
                        for link in sorted({h[3] for h in hits if h[3] >= 1}):  # link1 and up
                            touched.add(name)  # (the base stands on the table)
                            details.setdefault((link, name),
                                               f"link{link} touched the {name} {at}")
                    for c in scene.self_contacts(None, 0.0):  # no self-collision in the physics
                        touched.add("self")
                        details.setdefault((c.names, "self"), f"{c.names} (self-collision) {at}")
                    for c in scene.object_contacts(obj, None, 0.0):  # the object is visual-only
                        touched.add(f"{obj}-{c.obstacle}")
                        details.setdefault((obj, c.obstacle),
                                           f"the carried {obj} touched the {c.obstacle} {at}")
                    if time.monotonic() > deadline:
                        raise TimeoutError(
                            f"simulated execution of {task!r} exceeded {self.timeout_s:g} s"
                        )

            k = 0
            for a, b in zip(plan[:-1], plan[1:]):
                for n in range(1, per_interval + 1):
                    step(a + (b - a) * (n / per_interval), k)
                    k += 1
                executed.append(scene.get_q())
            for _ in range(settle_steps):
                step(plan[-1], k)
                k += 1
            executed[-1] = scene.get_q()
            for i, j in enumerate(ARM_JOINTS):  # leave the motors idle for kinematic users
                p.setJointMotorControl2(scene.arm, j, p.VELOCITY_CONTROL, force=0.0,
                                        physicsClientId=cid)
        done = np.array(executed)
        return ExecutionResult(
            executed_path=done,
            style_cm=robot.measure_style(done, task),
            task_error_cm=robot.task_error(done, task),
            max_tracking_error_rad=float(np.abs(done - plan).max()),
            contacts=tuple(sorted(touched)),
            contact_details=tuple(details.values()),
        )
