"""The simulated robot-study user of the 1D slider (PECAN or SeGMA behind it, it is not told).

It keeps every (task, slider value, perceived distance) it has seen with one interface and believes
the slider means roughly the same in every task: observations from another task count with extra
noise (`transfer_noise`). Its picture is a GP over the slider with a linear trend
(`study.simulated.inverse`). Where previews are allowed it previews its best guess until a preview
looks within 80 % of the tolerance (or `max_previews` are used), then executes at that position;
where they are not (Pour Coffee) it executes its best guess at once. It starts at a random position.
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from study.simulated.axes import StyleAxes
from study.simulated.inverse import ResponseModel, slider_grid
from study.simulated.params import ParticipantParams

AIM = 0.8  # a preview within AIM × tolerance is good enough to execute


class SliderUser:
    """Chooses previews and executions; all randomness from `rng` (perception, motor, start)."""

    def __init__(self, params: ParticipantParams, rng: np.random.Generator, axes: Callable[[str], StyleAxes]) -> None:
        self.params, self.rng, self.axes = params, rng, axes
        self._obs: list[tuple[int, str, float, float]] = []  # (target id, task, value, perceived normalised style)
        self._last_preview: Optional[tuple[int, float, float]] = None  # (target id, value, perceived)
        self._grid = slider_grid()

    def _picture(self, task: str, target_id: int) -> ResponseModel:
        p = self.params
        model = ResponseModel(lambda z: np.full((len(z), 1), 0.5), p.lengthscale, signal_sd=0.2, linear_sd=0.4)
        for tid, t, v, u in self._obs:
            if not p.memory and tid != target_id:
                continue
            noise = p.perception_noise if t == task else float(np.hypot(p.perception_noise, p.transfer_noise))
            model.observe(np.array([v]), np.array([u]), noise)
        return model

    def act(self, target_id: int, task: str, style_cm: float, tolerance_cm: float, preview_allowed: bool, previews: int) -> tuple[bool, float]:
        """(preview?, slider value) for the current target."""
        ax = self.axes(task)
        goal, tol = float(ax.norm([style_cm])[0]), float(ax.scale([tolerance_cm])[0])
        last = self._last_preview
        if last is not None and last[0] == target_id and abs(last[2] - goal) <= AIM * tol:
            return False, last[1]  # the preview looked right: execute there
        model = self._picture(task, target_id)
        if model.n_observations == 0:
            v = float(self.rng.uniform(-1.0, 1.0))
        else:
            v = float(model.best(self._grid, np.array([goal]), np.array([max(tol, 1e-6)]))[0])
            v = float(np.clip(v + self.rng.normal(0.0, self.params.click_noise), -1.0, 1.0))
        preview = preview_allowed and previews < self.params.max_previews
        return preview, v

    def observe(self, target_id: int, task: str, value: float, style_cm: float, preview: bool) -> None:
        """Add what a preview or an execution at `value` showed (the measured distance, cm)."""
        u = float(self.axes(task).norm([style_cm])[0]) + float(self.rng.normal(0.0, self.params.perception_noise))
        self._obs.append((target_id, task, float(value), u))
        self._last_preview = (target_id, float(value), u) if preview else None
