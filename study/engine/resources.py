"""What the engine needs besides the database: models and measuring functions, injected.

The app and the pilot pass them in (`study.models.load_resources` builds the real ones); tests pass
small fakes with the same attributes (`tests/study/fakes.py`). The engine never loads models itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Union

import numpy as np


@dataclass
class LoadedModel:
    """A trained style model plus the map from environment task name to its latent task id.

    The participant's interface coordinate z (the square's or the slider's [-1, 1]^d) is mapped
    linearly onto the box [latent_low, latent_high] of the model's latent style space before
    decoding: the box spanned by the encoded *labelled extremes* of the training demos. Without
    it a corner of the square decodes a point the model never saw (tanh codes of the extremes sit
    well inside ±1, and SeGMA's latent is unbounded), which gave styles such as 174 km/h with a
    212 ft gap. With no box (None) z is used as it is.
    """

    model: Any  # pecan.interface.StyleModel: decode(z, task=None)
    task_index: dict[str, int]
    latent_low: Optional[np.ndarray] = None  # (style_dim,)
    latent_high: Optional[np.ndarray] = None  # (style_dim,)

    def to_latent(self, z: np.ndarray) -> np.ndarray:
        """Interface coordinate z in [-1, 1]^d -> the model's latent style."""
        z = np.asarray(z, dtype=np.float64)
        if self.latent_low is None or self.latent_high is None:
            return z
        low, high = np.asarray(self.latent_low, float), np.asarray(self.latent_high, float)
        return low + (z + 1.0) * 0.5 * (high - low)

    def decode_all(self, z: np.ndarray, tasks: tuple[str, ...]) -> dict[str, np.ndarray]:
        """Decode style `z` once for every latent task; return {environment task: states}."""
        decoded = np.asarray(self.model.decode(self.to_latent(z)))
        return {t: decoded[self.task_index[t]] for t in tasks}

    def decode_task(self, z: np.ndarray, task: str) -> np.ndarray:
        """Decode style `z` in one environment task."""
        return np.asarray(self.model.decode(self.to_latent(z), task=self.task_index[task]))


@dataclass
class DrivingResources:
    """Driving: models per square-interface method, the style measure, and the APReL pools.

    `measure(states, task, dt) -> (max_speed_kmh, min_gap_ft)`; `demo_styles` (n, 2) are the
    training demos' styles (km/h, ft), which targets keep away from. For APReL, `pools` maps task ->
    `study.preference.PreferencePool` (features (P, 2), indices into the data set, styles (P, 2)),
    `dataset_states` (N, T, 4) and `dataset_styles` (N, 2) measured styles of the data set.
    """

    models: dict[str, LoadedModel]
    measure: Callable[[np.ndarray, str, float], tuple[float, float]]
    dt: float
    demo_styles: np.ndarray
    pools: Optional[dict[str, Any]] = None
    dataset_states: Optional[np.ndarray] = None
    dataset_styles: Optional[np.ndarray] = None
    learned_behaviour: Optional[Callable[[Any, dict[str, Any]], dict[str, int]]] = None
    speed_range: tuple[float, float] = (40.0, 100.0)
    gap_range: tuple[float, float] = (10.0, 30.0)
    # render(states, task, dt) -> GIF bytes; None: study.envs.driving.render_trajectory
    render: Optional[Callable[[np.ndarray, str, float], bytes]] = None

    def style_ranges(self, task: Optional[str] = None) -> list[tuple[float, float]]:
        """(low, high) per style dimension, the same in every task: [(km/h), (ft)]."""
        return [tuple(self.speed_range), tuple(self.gap_range)]

    def demos_for(self, task: Optional[str] = None) -> np.ndarray:
        """The training demos' styles (n, 2) that targets keep away from."""
        return self.demo_styles


@dataclass
class RobotResources:
    """Robot: models per slider method, style measure (cm) and the robot backend.

    `measure(joint_path, task) -> cm` scores previews; `backend.execute(joint_path, task)` returns
    an object with `executed_path`, `style_cm`, `task_error_cm`; `style_range(task) -> (min, max)`
    cm; `demo_styles[task]` the training demos' styles (cm), which targets keep away from.
    """

    models: dict[str, LoadedModel]
    measure: Callable[[np.ndarray, str], float]
    backend: Any
    style_range: Callable[[str], tuple[float, float]]
    demo_styles: dict[str, np.ndarray] = field(default_factory=dict)
    # render(joint_path, task) -> GIF bytes; None: study.envs.robot.render_path
    render: Optional[Callable[[np.ndarray, str], bytes]] = None

    def style_ranges(self, task: Optional[str]) -> list[tuple[float, float]]:
        """[(min_cm, max_cm)] of `task`."""
        if task is None:
            raise ValueError("robot style ranges are per task")
        return [tuple(self.style_range(task))]

    def demos_for(self, task: Optional[str]) -> np.ndarray:
        """The training demos' styles (cm) in `task`, which targets keep away from."""
        return np.asarray(self.demo_styles.get(task, np.empty(0)), dtype=np.float64)


Resources = Union[DrivingResources, RobotResources]
ResourcesFor = Callable[[Any, str], Resources]  # (protocol, participant code) -> resources
