"""Small, fast stand-ins for the trained models and simulators (tests and app dry runs only).

Tests import this module as `study_fakes` (registered by tests/study/conftest.py). The app loads
it for a dry run through its resources switch:
`PECAN_STUDY_RESOURCES=tests/study/fakes.py:app_resources` (see `study.app.dev`).

The fake driving model decodes z linearly into a style — speed = 70 + 30·z₁ km/h, gap =
20 + 10·z₂ ft (intersection: +3 km/h, a slightly inconsistent task) — written into the first state
of a tiny trajectory, and `fake_driving_measure` reads it back. The fake robot model maps the
slider value v to a distance of 20 + 15·v cm, the fake backend "executes" with a +0.5 cm offset.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from study.domain import DOMAINS
from study.engine.resources import DrivingResources, LoadedModel, RobotResources

FAKES_APP = f"{__file__}:app_resources"  # the value of PECAN_STUDY_RESOURCES that serves these fakes
DRIVING_TASKS = DOMAINS["driving"].task_ids
ROBOT_TASKS = DOMAINS["robot"].task_ids
T_STEPS = 6


def fake_gif(*_args: object) -> bytes:
    """A tiny two-frame GIF standing in for a rendered animation."""
    import io

    from PIL import Image

    frames = [Image.new("P", (64, 32), color=c) for c in (1, 2)]
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:], duration=200, loop=0)
    return buf.getvalue()


def _states(speed: float, gap: float) -> np.ndarray:
    s = np.zeros((T_STEPS, 4))
    s[:, 0] = np.linspace(0.0, 1.0, T_STEPS)
    s[0, 2], s[0, 3] = speed, gap
    return s


class FakeDrivingModel:
    """decode(z) -> (2, T, 4) whose first state carries (speed, gap) of the linear map above."""

    n_tasks, style_dim = 2, 2
    offsets = (0.0, 3.0)

    def decode(self, z: np.ndarray, task: Optional[int] = None) -> np.ndarray:
        z = np.asarray(z, dtype=np.float64).reshape(2)
        out = np.stack([_states(70.0 + 30.0 * z[0] + off, 20.0 + 10.0 * z[1]) for off in self.offsets])
        return out if task is None else out[task]


def fake_driving_measure(states: np.ndarray, task: str, dt: float) -> tuple[float, float]:
    """Reads back what FakeDrivingModel wrote; ValueError on NaN like the real measure."""
    arr = np.asarray(states, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 4 or not np.all(np.isfinite(arr)):
        raise ValueError(f"states must be a finite (T, 4) array, got shape {arr.shape}")
    return float(arr[0, 2]), float(arr[0, 3])


@dataclass(frozen=True)
class FakeDataset:
    """The 176-style grid in both tasks, with fake states (what study.preference needs)."""

    states: np.ndarray
    measured: np.ndarray
    commanded: np.ndarray
    task_ids: np.ndarray
    tasks: tuple[str, ...] = DRIVING_TASKS
    dt: float = 0.1


def fake_driving_dataset(grid: tuple[int, int] = (16, 11)) -> FakeDataset:
    """`grid` = (number of speeds, number of gaps); the paper's pool is 16 × 11 = 176 styles."""
    speeds, gaps = np.linspace(40, 100, grid[0]), np.linspace(10, 30, grid[1])
    grid = np.array([(s, g) for s in speeds for g in gaps])
    styles = np.concatenate([grid, grid])
    states = np.stack([_states(s, g) for s, g in styles])
    task_ids = np.repeat([0, 1], len(grid))
    return FakeDataset(states, styles.copy(), styles.copy(), task_ids)


def fake_driving_resources(with_pools: bool = True, grid: tuple[int, int] = (16, 11)) -> DrivingResources:
    """Driving resources with the fake model for `pecan` and real APReL pools on the fake grid
    (a smaller `grid` makes query selection much faster in tests)."""
    from study.preference import driving_pool, learned_behaviour

    ds = fake_driving_dataset(grid)
    pools = {t: driving_pool(ds, t) for t in DRIVING_TASKS} if with_pools else None
    corners = np.array([(40, 10), (40, 30), (100, 10), (100, 30)], dtype=float)
    return DrivingResources(
        models={"pecan": LoadedModel(FakeDrivingModel(), {"highway": 0, "intersection": 1})},
        measure=fake_driving_measure, dt=ds.dt, demo_styles=corners, pools=pools,
        dataset_states=ds.states, dataset_styles=ds.measured, learned_behaviour=learned_behaviour,
        render=fake_gif,
    )


class FakeRobotModel:
    """decode([v], task) -> (T, 1) path whose first value is the distance 20 + 15·v (+ task offset)."""

    n_tasks, style_dim = 3, 1

    def __init__(self, offset: float = 0.0):
        self.offset = offset

    def decode(self, z: np.ndarray, task: Optional[int] = None) -> np.ndarray:
        d = 20.0 + 15.0 * float(np.asarray(z).reshape(-1)[0]) + self.offset
        path = np.full((T_STEPS, 1), d)
        return np.stack([path] * 3) if task is None else path


@dataclass(frozen=True)
class FakeExecution:
    executed_path: np.ndarray
    style_cm: float
    task_error_cm: float


class FakeBackend:
    """'Executes' a path: measured style = planned + 0.5 cm, task error 1 cm; counts executions."""

    def __init__(self) -> None:
        self.executions = 0

    def execute(self, joint_path: np.ndarray, task: str) -> FakeExecution:
        self.executions += 1
        return FakeExecution(np.asarray(joint_path), float(joint_path[0, 0]) + 0.5, 1.0)


def fake_robot_resources() -> RobotResources:
    """Robot resources: PECAN and SeGMA fakes (SeGMA offset by 2 cm), style range 5–35 cm."""
    index = {t: i for i, t in enumerate(ROBOT_TASKS)}
    return RobotResources(
        models={"pecan": LoadedModel(FakeRobotModel(), index), "segma": LoadedModel(FakeRobotModel(2.0), index)},
        measure=lambda path, task: float(np.asarray(path)[0, 0]),
        backend=FakeBackend(),
        style_range=lambda task: (5.0, 35.0),
        demo_styles={t: np.array([5.0, 35.0]) for t in ROBOT_TASKS},
        render=fake_gif,
    )


def app_resources(protocol, code: str):
    """The app's dry-run loader (`PECAN_STUDY_RESOURCES=tests/study/fakes.py:app_resources`):
    robot fakes, or driving fakes on an 8 × 6 grid (fast query selection)."""
    return fake_robot_resources() if protocol.domain == "robot" else fake_driving_resources(grid=(8, 6))


class SceneHoldingMeasure:
    """A robot measure that holds the process's pybullet lock (`SCENE_LOCK`) for `seconds`, as a
    real measure or rendering does while it uses the scene; reads the distance like the fake one.
    Picklable, so the app's worker processes can run it."""

    def __init__(self, seconds: float):
        self.seconds = seconds

    def __call__(self, path: np.ndarray, task: str) -> float:
        import time

        from study.envs.robot_scene import SCENE_LOCK

        with SCENE_LOCK:
            time.sleep(self.seconds)
        return float(np.asarray(path)[0, 0])


class SceneHoldingBackend(FakeBackend):
    """FakeBackend whose execution holds the pybullet lock for `seconds` (a simulated arm)."""

    def __init__(self, seconds: float):
        super().__init__()
        self.seconds = seconds

    def execute(self, joint_path: np.ndarray, task: str) -> FakeExecution:
        SceneHoldingMeasure(self.seconds)(joint_path, task)
        return super().execute(joint_path, task)


def scene_holding_gif(path: np.ndarray, task: str) -> bytes:
    """fake_gif drawn while holding the pybullet lock for 0.1 s (robot rendering)."""
    SceneHoldingMeasure(0.1)(path, task)
    return fake_gif()


def die_once(marker: str) -> str:
    """Kill the calling process the first time (no `marker` file yet); return "survived" after."""
    import os
    from pathlib import Path

    if not Path(marker).exists():
        Path(marker).touch()
        os._exit(3)
    return "survived"
