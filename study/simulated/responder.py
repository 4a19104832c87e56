"""The simulated answerer of APReL's queries ("which of these two did you prefer?").

It prefers the trajectory whose style is closer to its target: P(choose A) = exp(−β d_A) /
(exp(−β d_A) + exp(−β d_B)), with d the Euclidean distance between the shown style and the target
in normalised units (km/h / 60, ft / 20) and β the rationality (`ParticipantParams.rationality`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from study.simulated.axes import StyleAxes


def choice_probability(style_a: Sequence[float], style_b: Sequence[float], target: Sequence[float], axes: StyleAxes, rationality: float) -> float:
    """P(the participant answers A) under the softmax on negative normalised distance."""
    goal = axes.norm(target)
    d_a = float(np.linalg.norm(axes.norm(style_a) - goal))
    d_b = float(np.linalg.norm(axes.norm(style_b) - goal))
    return float(1.0 / (1.0 + np.exp(-rationality * (d_b - d_a))))


class AprelResponder:
    """Answers 0 (A) or 1 (B); randomness from `rng` only."""

    def __init__(self, rationality: float, rng: np.random.Generator, axes: StyleAxes) -> None:
        self.rationality, self.rng, self.axes = float(rationality), rng, axes

    def answer(self, style_a: Sequence[float], style_b: Sequence[float], target: Sequence[float]) -> int:
        """The answer to one query showing styles A and B (style units) for `target`."""
        p_a = choice_probability(style_a, style_b, target, self.axes, self.rationality)
        return 0 if self.rng.random() < p_a else 1
