"""The simulated PECAN user of the 2D square (driving studies).

It looks at the four corners' behaviours it is shown (`SessionEngine.corners()`), perceiving each
task's style with Gaussian noise, and builds its picture of the square: bilinear interpolation
between the corners (`study.simulated.inverse`). For each target it clicks where that picture
predicts the target style in every task (distance in units of the tolerance), plus motor noise;
each click's outcome is perceived (with noise) and added as an observation, so the next click is
corrected toward the target around what it has seen. With `memory` the observations of earlier
targets (and of practice) stay; without, only the corners do.
"""

from __future__ import annotations

from typing import Mapping, Optional, Sequence

import numpy as np

from study.simulated.axes import StyleAxes
from study.simulated.inverse import ResponseModel, bilinear, square_grid
from study.simulated.params import ParticipantParams

REPEAT_RADIUS = 0.03  # a click this close to an earlier one of the same target is not repeated


class PecanClicker:
    """Clicks in [-1, 1]²; all randomness from `rng` (perception and motor noise)."""

    def __init__(self, params: ParticipantParams, rng: np.random.Generator, axes: StyleAxes, tasks: Sequence[str]) -> None:
        self.params, self.rng, self.axes, self.tasks = params, rng, axes, tuple(tasks)
        self.model: Optional[ResponseModel] = None
        self._n_corner_obs = 0
        self._target_id: Optional[int] = None
        self._tried: list[np.ndarray] = []
        self._grid = square_grid()

    def _perceive(self, style: Sequence[float]) -> np.ndarray:
        u = self.axes.norm(style)
        return u + self.rng.normal(0.0, self.params.perception_noise, size=u.shape)

    def _vector(self, per_task: Mapping[str, Sequence[float]], fallback: np.ndarray) -> np.ndarray:
        """Concatenate the perceived normalised styles of every task; a task without a measured
        style (a failed measurement) takes `fallback`'s slot."""
        d = len(self.axes.lo)
        parts = []
        for k, task in enumerate(self.tasks):
            style = per_task.get(task, ())
            parts.append(self._perceive(style) if len(style) == d else fallback[k * d:(k + 1) * d])
        return np.concatenate(parts)

    @property
    def ready(self) -> bool:
        """Whether the corners have been seen."""
        return self.model is not None

    def see_corners(self, corners: Mapping[tuple[float, float], Mapping[str, tuple[np.ndarray, tuple[float, ...]]]]) -> None:
        """Perceive the corners' styles ({z: {task: (states, style)}}) once and build the picture."""
        d = len(self.axes.lo)
        mid = np.full(d * len(self.tasks), 0.5)
        seen = {tuple(map(float, z)): self._vector({t: s for t, (_, s) in per.items()}, mid) for z, per in corners.items()}
        missing = {(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)} - set(seen)
        if missing:
            raise ValueError(f"the corners shown lack {sorted(missing)}")
        self.model = ResponseModel(bilinear(seen), self.params.lengthscale)
        for z, y in seen.items():
            self.model.observe(np.array(z), y, self.params.perception_noise)
        self._n_corner_obs = self.model.n_observations

    def _start_target(self, target_id: int) -> None:
        if target_id != self._target_id:
            self._target_id, self._tried = target_id, []
            if not self.params.memory:
                self.model.forget(self._n_corner_obs)

    def choose(self, target_id: int, style: Sequence[float], tolerance: Sequence[float]) -> tuple[float, float]:
        """Where to click for target `style` ± `tolerance` (style units), given what was seen."""
        if self.model is None:
            raise RuntimeError("see_corners() must come before choose()")
        self._start_target(target_id)
        n = len(self.tasks)
        goal = np.tile(self.axes.norm(style), n)
        tol = np.tile(np.maximum(self.axes.scale(tolerance), 1e-6), n)
        grid = self._grid
        if self._tried:
            near = np.min(np.linalg.norm(grid[:, None, :] - np.stack(self._tried)[None], axis=-1), axis=1)
            grid = grid[near > REPEAT_RADIUS]
        z = self.model.best(grid, goal, tol) + self.rng.normal(0.0, self.params.click_noise, size=2)
        z = np.clip(z, -1.0, 1.0)
        self._tried.append(z)
        return float(z[0]), float(z[1])

    def observe(self, z: Sequence[float], outcomes: Sequence[object]) -> None:
        """Add what the click at `z` produced (`db.values.Outcome`s with .task and .style)."""
        zz = np.asarray(z, dtype=np.float64)
        fallback = self.model.predict(zz[None])[0]
        y = self._vector({o.task: o.style for o in outcomes}, fallback)
        self.model.observe(zz, y, self.params.perception_noise)
