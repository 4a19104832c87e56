"""Benchmark provider for the user study's robot-arm tasks (`robot-arm`, SPEC §4, 1-D style).

Ξ: every task (Handover Plate, Place Cup, Pour Coffee) at 11 evenly spaced styles over the
demonstrator's range, 20, 22, ..., 40 cm from the user: the two extremes and 9 intermediate
styles, each the canonical demonstrator path (shape seed 0) of `study.envs.robot.generate_demo`,
so 33 trajectories (20, 6) of joint positions (rad). The style is measured from the joints by FK
(`study.envs.robot.measure_style`: smallest distance between the user's axis and the flange
path, cm). Training set per task: the 2 extremes labelled (0 = closest, 1 = farthest) + 1 random
intermediate unlabeled, as in Study 1's shared demos. Tolerance: the study's 3 cm
(study/protocols/robot.yaml).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from study.benchmark.envs import BenchmarkData, Selection, StyleSpace

N_STYLES = 11
TOLERANCE_CM = 3.0  # study/protocols/robot.yaml: success within 3 cm of the target
LABEL_MODES = ("extremes", "intermediate")


@lru_cache(maxsize=2)
def _build(n_styles: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    from study.envs import robot

    lo, hi = robot.style_range(robot.TASKS[0])
    styles = np.linspace(lo, hi, n_styles)
    trajs, tasks, commanded, measured = [], [], [], []
    for t, task in enumerate(robot.TASKS):
        for s in styles:
            q = robot.generate_demo(task, float(s))
            trajs.append(q)
            tasks.append(t)
            commanded.append([s])
            measured.append([robot.measure_style(q, task)])
    return np.stack(trajs), np.asarray(tasks, dtype=np.int64), np.asarray(commanded), np.asarray(measured)


def _style_space() -> StyleSpace:
    from study.envs.robot_geometry import STYLE_RANGE_CM

    return StyleSpace(names=("distance to user",), units=("cm",), low=(float(STYLE_RANGE_CM[0]),),
                      high=(float(STYLE_RANGE_CM[1]),), tolerance=(TOLERANCE_CM,))


@dataclass(frozen=True)
class RobotArmProvider:
    """Robot arm: 3 tasks x 11 styles (see the module docstring)."""

    n_styles: int = N_STYLES
    path: str | None = None  # no data-set file: the demos are computed (~2 s); --data is refused
    name: str = "robot-arm"
    style_space: StyleSpace = _style_space()
    n_extremes_per_task: int = 2
    default_n_random_per_task: int = 1

    def load(self) -> BenchmarkData:
        if self.path is not None:
            raise ValueError(f"{self.name} has no data-set file (its demos are computed); drop --data")
        x, tasks, commanded, measured = _build(self.n_styles)
        return BenchmarkData(
            env=self.name, trajectories=x, task_ids=tasks, measured=measured, commanded=commanded,
            n_tasks=3, style_dim=1, raw=None, label_corners=np.array([[-1.0], [1.0]]),
        )

    def select(self, data: BenchmarkData, seed: int, n_random_per_task: int, label_mode: str) -> Selection:
        """Per task: the 2 labelled styles, then `n_random_per_task` others unlabeled, drawn by
        numpy default_rng(seed). "extremes": closest (0) and farthest (1); "intermediate"
        (Ours-X): 2 random intermediate styles, the same in every task, labelled by distance."""
        if label_mode not in LABEL_MODES:
            raise ValueError(f"unknown label_mode {label_mode!r}; expected one of {list(LABEL_MODES)}")
        if isinstance(n_random_per_task, bool) or not isinstance(n_random_per_task, (int, np.integer)) \
                or n_random_per_task < 0:
            raise ValueError(f"n_random_per_task must be a non-negative integer; got {n_random_per_task!r}")
        n = self.n_styles
        rng = np.random.default_rng(seed)
        ends = np.array([0, n - 1])
        inner = np.arange(1, n - 1)
        labelled = ends if label_mode == "extremes" else np.sort(rng.choice(inner, 2, replace=False))
        rest = np.setdiff1d(inner if label_mode == "extremes" else np.arange(n), labelled)
        if n_random_per_task > rest.size:
            raise ValueError(f"n_random_per_task={n_random_per_task} exceeds the {rest.size} unlabeled styles per task")
        indices, labels = [], []
        for task in range(data.n_tasks):
            extra = np.sort(rng.choice(rest, size=int(n_random_per_task), replace=False))
            indices += (task * n + labelled).tolist() + (task * n + extra).tolist()
            labels += [0, 1] + [-1] * extra.size
        return Selection(np.asarray(indices, dtype=np.int64), np.asarray(labels, dtype=np.int64))

    def measure(self, data: BenchmarkData, states: np.ndarray, task: int) -> np.ndarray:
        """FK measure of each path; a path outside the joint limits is unmeasurable (NaN), as the
        study's backend refuses to execute it (`robot.as_joint_path`)."""
        from pecan.decoded import per_point_measure
        from study.envs import robot

        return per_point_measure(lambda traj, k: robot.measure_style(traj, robot.TASKS[k]), 1)(states, task)

    def style_measure(self, data: BenchmarkData, sel: Selection) -> Any:
        """The FK measure in torch for `pecan-measured` (scale: the env's tolerance, cm)."""
        from study.envs import robot
        from study.envs.robot_style_torch import robot_style_measure

        tasks = [robot.TASKS[t] for t in data.task_ids[sel.indices]]
        return robot_style_measure(tasks, self.style_space.tolerance[0])
