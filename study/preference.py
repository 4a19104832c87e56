"""Driving features and pools for the active preference learning baseline (SPEC §5, issue 7).

A trajectory's features are its *measured* style (max speed km/h, min gap ft), min-max normalised
to [0, 1] over the pool of its task; a feature constant over the pool maps to 0 (no division by
zero). The baseline has direct access to these true style features; PECAN must learn them.

Two feature maps (`features=`):
- ``"linear"`` (SPEC §5, the default): φ = (s, g), the normalised speed and gap. A linear reward
  w·φ over a rectangular grid of styles is always maximised at a corner, so the learned behaviour
  can only ever be one of the four extreme styles.
- ``"quadratic"``: φ = (u, v, -u², -v²) with u = 2s - 1, v = 2g - 1 in [-1, 1]. Still a linear
  reward over known features, but one whose optimum can lie inside the grid (w = (0, 0, 1, 1)/√2
  prefers the middle style), so a user who wants 70 km/h can be represented at all.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from aprel_baseline import SamplingBelief, best_trajectory


class StyleDataset(Protocol):
    """What the pools need from `study.datasets.driving.DrivingDataset`."""

    measured: np.ndarray  # (N, 2) measured (km/h, ft)
    task_ids: np.ndarray  # (N,) ints indexing `tasks`
    tasks: tuple[str, ...]


@dataclass(frozen=True)
class PreferencePool:
    """The query pool of one task: normalised features, data set indices and measured styles."""

    task: str
    features: np.ndarray  # (n, 2) in [0, 1] ("linear") or (n, 4) ("quadratic")
    indices: np.ndarray  # (n,) indices into the data set
    styles: np.ndarray  # (n, 2) measured (km/h, ft)
    offset: np.ndarray  # (2,) per-feature minimum over the pool
    scale: np.ndarray  # (2,) per-feature range (1 where the range is 0)
    feature_map: str = "linear"  # see FEATURE_MAPS

    def to_features(self, styles: Any) -> np.ndarray:
        """Map styles (..., 2) in (km/h, ft) to this pool's feature space (same normalisation)."""
        arr = np.asarray(styles, dtype=float)
        if arr.shape[-1:] != (self.offset.size,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"styles must be finite with last dimension {self.offset.size}, got shape {arr.shape}")
        return expand_features((arr - self.offset) / self.scale, self.feature_map)


def minmax_normalise(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(normalised, offset, scale) per column; a constant column gets scale 1 and maps to 0."""
    offset = values.min(axis=0)
    spread = values.max(axis=0) - offset
    scale = np.where(spread > 0, spread, 1.0)
    return (values - offset) / scale, offset, scale


FEATURE_MAPS = ("linear", "quadratic")


def expand_features(normalised: np.ndarray, features: str) -> np.ndarray:
    """Apply a feature map (see the module docstring) to min-max normalised styles (..., 2)."""
    if features == "linear":
        return normalised
    if features == "quadratic":
        centred = 2.0 * np.asarray(normalised, dtype=float) - 1.0
        return np.concatenate([centred, -(centred**2)], axis=-1)
    raise ValueError(f"unknown feature map {features!r}; valid: {', '.join(FEATURE_MAPS)}")


def driving_pool(dataset: StyleDataset, task: str, features: str = "linear") -> PreferencePool:
    """The pool of every trajectory of `task` in the data set, with features normalised over it.

    `features` picks the feature map: "linear" (SPEC §5) or "quadratic" (module docstring).
    """
    if features not in FEATURE_MAPS:
        raise ValueError(f"unknown feature map {features!r}; valid: {', '.join(FEATURE_MAPS)}")
    tasks = tuple(dataset.tasks)
    if task not in tasks:
        raise ValueError(f"unknown task {task!r}; the data set has {', '.join(tasks)}")
    measured = np.asarray(dataset.measured, dtype=float)
    task_ids = np.asarray(dataset.task_ids)
    if measured.ndim != 2 or measured.shape[1] != 2 or task_ids.shape != (measured.shape[0],):
        raise ValueError(
            f"dataset.measured must be (N, 2) and task_ids (N,), got {measured.shape} and {task_ids.shape}"
        )
    indices = np.flatnonzero(task_ids == tasks.index(task))
    if indices.size == 0:
        raise ValueError(f"the data set has no trajectories of task {task!r}")
    styles = measured[indices]
    if not np.all(np.isfinite(styles)):
        raise ValueError(f"measured styles of task {task!r} contain NaN or infinite values")
    normalised, offset, scale = minmax_normalise(styles)
    return PreferencePool(
        task, expand_features(normalised, features), indices, styles.copy(), offset, scale, features
    )


def learned_behaviour(belief: SamplingBelief, pools: Mapping[str, PreferencePool]) -> dict[str, int]:
    """Per task, the data set index of the pool trajectory with the highest estimated reward."""
    return {task: int(pool.indices[best_trajectory(belief, pool.features)]) for task, pool in pools.items()}
