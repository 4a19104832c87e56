"""Benchmark environments: where a run's data set and training-set selection come from.

An `EnvProvider` loads the full trajectory set Ξ once (`load`) and picks a seeded training set
(`select`). The runner only talks to this protocol, so tests inject a tiny synthetic provider and
new environments plug in without touching the runner. Providers must be picklable (module-level
classes) because `--jobs N` rebuilds them in worker processes.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np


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


@dataclass(frozen=True)
class Selection:
    """A training set: indices into Ξ and style labels (-1 = unlabeled)."""

    indices: np.ndarray
    labels: np.ndarray


class EnvProvider(Protocol):
    name: str

    def load(self) -> BenchmarkData:
        """The full data set Ξ (deterministic)."""

    def select(self, data: BenchmarkData, seed: int, n_random_per_task: int, label_mode: str) -> Selection:
        """Seeded training set: corners (label_mode="extremes") or intermediate styles labelled."""


@dataclass(frozen=True)
class DrivingProvider:
    """The 352-trajectory driving set of `study.datasets.driving` (cached file, built on first use)."""

    path: str | None = None
    name: str = "driving"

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
        )

    def select(self, data: BenchmarkData, seed: int, n_random_per_task: int, label_mode: str) -> Selection:
        from study.datasets.driving import select_training_set

        sel = select_training_set(data.raw, seed, n_random_per_task=n_random_per_task, label_mode=label_mode)
        return Selection(np.asarray(sel.indices, dtype=np.int64), np.asarray(sel.labels, dtype=np.int64))


def available_envs() -> dict[str, EnvProvider]:
    """Environment name -> provider, for the environments whose data code exists in this tree."""
    envs: dict[str, EnvProvider] = {"driving": DrivingProvider()}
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
