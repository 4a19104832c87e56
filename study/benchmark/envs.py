"""Benchmark environments: where a run's data set and training-set selection come from.

An `EnvProvider` loads the full trajectory set Ξ once (`load`) and picks a seeded training set
(`select`). The runner only talks to this protocol, so tests inject a tiny synthetic provider and
new environments plug in without touching the runner. Providers must be picklable (module-level
classes) because `--jobs N` and `--scheduler` rebuild them in worker processes.
"""

from __future__ import annotations

import importlib.util
import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np


@dataclass(frozen=True)
class StyleSpace:
    """An environment's style dimensions: names, units, the demonstrated range and the study's
    "same style" tolerance per dimension (in the units)."""

    names: tuple[str, ...]
    units: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]
    tolerance: tuple[float, ...]

    def __post_init__(self) -> None:
        n = len(self.names)
        for field_name in ("units", "low", "high", "tolerance"):
            if len(getattr(self, field_name)) != n:
                raise ValueError(f"StyleSpace.{field_name} needs {n} entries (one per style dimension)")
        if any(h <= lo for lo, h in zip(self.low, self.high)):
            raise ValueError(f"StyleSpace: high must exceed low; got {self.low} .. {self.high}")

    @property
    def dim(self) -> int:
        return len(self.names)


@dataclass(frozen=True)
class BenchmarkData:
    """The full trajectory set Ξ of an environment, with the ground truth the metrics need.

    trajectories (N, T, D) states; task_ids (N,) true task; measured (N, S) style measured from the
    states (monotonicity, disentanglement); commanded (N, S) the style the demo was generated with
    (inconsistency groups trajectories by it); raw: the environment's own data-set object.
    """

    env: str
    trajectories: np.ndarray
    task_ids: np.ndarray
    measured: np.ndarray
    commanded: np.ndarray
    n_tasks: int
    style_dim: int
    raw: Any = None
    label_corners: np.ndarray | None = None


@dataclass(frozen=True)
class Selection:
    """A training set: indices into Ξ and style labels (-1 = unlabeled)."""

    indices: np.ndarray
    labels: np.ndarray


class EnvProvider(Protocol):
    name: str
    style_space: StyleSpace

    def load(self) -> BenchmarkData:
        """The full data set Ξ (deterministic)."""

    def select(self, data: BenchmarkData, seed: int, n_random_per_task: int, label_mode: str) -> Selection:
        """Seeded training set: corners (label_mode="extremes") or intermediate styles labelled."""

    def measure(self, data: BenchmarkData, states: np.ndarray, task: int) -> np.ndarray:
        """(N, T, D) states decoded in true task `task` -> (N, S) styles in the style's units,
        measured as the environment measures demonstrations; NaN rows where unmeasurable."""


@dataclass(frozen=True)
class DrivingProvider:
    """The 352-trajectory driving set of `study.datasets.driving` (cached file, built on first use)."""

    path: str | None = None
    name: str = "driving"
    style_space: StyleSpace = StyleSpace(
        names=("max speed", "min gap"), units=("km/h", "ft"), low=(40.0, 10.0), high=(100.0, 30.0),
        tolerance=(15.0, 5.0),  # Study 2's success tolerance (SPEC §6)
    )

    def load(self) -> BenchmarkData:
        from study.datasets.driving import load_or_build_driving_dataset

        ds = load_or_build_driving_dataset(Path(self.path) if self.path else None)
        return BenchmarkData(
            env=self.name,
            trajectories=np.asarray(ds.states, dtype=np.float64),
            task_ids=np.asarray(ds.task_ids, dtype=np.int64),
            measured=np.asarray(ds.measured, dtype=np.float64),
            commanded=np.asarray(ds.commanded, dtype=np.float64),
            n_tasks=len(ds.tasks),
            style_dim=2,
            raw=ds,
            label_corners=np.array(list(itertools.product([-1.0, 1.0], repeat=2))),  # CORNERS' order
        )

    def select(self, data: BenchmarkData, seed: int, n_random_per_task: int, label_mode: str) -> Selection:
        from study.datasets.driving import select_training_set

        sel = select_training_set(data.raw, seed, n_random_per_task=n_random_per_task, label_mode=label_mode)
        return Selection(np.asarray(sel.indices, dtype=np.int64), np.asarray(sel.labels, dtype=np.int64))

    def measure(self, data: BenchmarkData, states: np.ndarray, task: int) -> np.ndarray:
        from pecan.decoded import per_point_measure
        from study.envs.driving import measure_style

        tasks, dt = data.raw.tasks, float(data.raw.dt)
        return per_point_measure(lambda traj, k: measure_style(traj, tasks[k], dt), 2)(states, task)

    def style_measure(self, data: BenchmarkData, sel: Selection) -> Any:
        """The driving measure in torch for `pecan-measured` (scale: the study tolerance)."""
        from study.envs.driving_style import driving_style_measure

        tasks = [data.raw.tasks[t] for t in data.task_ids[sel.indices]]
        return driving_style_measure(tasks, float(data.raw.dt), data.trajectories.shape[1], self.style_space.tolerance)


def available_envs() -> dict[str, EnvProvider]:
    """Environment name -> provider, for the environments whose data code exists in this tree
    (`platforms` needs robosuite and mujoco installed; `reach-3` and `reach-2` are the held-out
    planar-reach family of docs/heldout.md)."""
    from study.benchmark.env_polynomial import PolynomialProvider
    from study.benchmark.env_reach import VARIANTS, ReachProvider
    from study.benchmark.env_robot_arm import RobotArmProvider

    envs: dict[str, EnvProvider] = {"driving": DrivingProvider()}
    if has_module("robosuite") and has_module("mujoco"):
        from study.benchmark.env_platforms import PlatformsProvider

        envs["platforms"] = PlatformsProvider()
    for d in (4, 5, 6):
        envs[f"polynomial-{d}"] = PolynomialProvider(dim=d, name=f"polynomial-{d}")
    envs["robot-arm"] = RobotArmProvider()
    for name in VARIANTS:
        envs[name] = ReachProvider(name=name)
    return envs


def get_env(name: str) -> EnvProvider:
    """The provider called `name`; ValueError listing the valid names otherwise."""
    envs = available_envs()
    if name not in envs:
        raise ValueError(f"unknown env {name!r}; valid envs: {', '.join(sorted(envs))}")
    return envs[name]


def has_module(name: str) -> bool:
    """True if `name` can be imported (without importing it)."""
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:
        return False
