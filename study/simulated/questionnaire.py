"""Questionnaire answers and the final preference, from a latent attitude per method.

After a method's test block the participant forms an attitude (7-point Likert units):
mean 2 + 4 · quality, quality in [0, 1] from its own experience with the method (60 % its success
rate, 40 % how few attempts it needed), plus Gaussian noise `attitude_sd` drawn once per method. Each
scale shifts it by a small per-participant offset (sd 0.3), each item adds noise `item_noise`; a
reverse-scored (negatively worded) item is answered 8 − x, so scoring (8 − answer) recovers x. Answers
are rounded and clipped to 1..7. The final preference is the method with the higher attitude on the
Prefer scale. Items that share an attitude but carry independent noise give realistic Cronbach's
alphas (about 0.7–0.9 for the default noises, never exactly 1).
"""

from __future__ import annotations

from typing import Mapping, Optional, Sequence

import numpy as np

from study.simulated.params import ParticipantParams

SCALE_OFFSET_SD = 0.3  # Likert points


def experience_quality(success_rate: float, mean_attempts: float, limit: Optional[int]) -> float:
    """How well a method went for the participant, in [0, 1] (1: every target at the first try)."""
    if limit is not None and limit > 1:
        few = 1.0 - (mean_attempts - 1.0) / (limit - 1.0)
    else:
        few = 1.0 / max(mean_attempts, 1.0)
    return float(np.clip(0.6 * success_rate + 0.4 * few, 0.0, 1.0))


class SurveyAnswerer:
    """Likert answers per method; randomness from `rng` only."""

    def __init__(self, params: ParticipantParams, rng: np.random.Generator) -> None:
        self.params, self.rng = params, rng
        self.attitudes: dict[str, float] = {}
        self._offsets: dict[tuple[str, str], float] = {}

    def form_attitude(self, method: str, quality: float) -> float:
        """The latent attitude towards `method` (drawn once; later calls return it)."""
        if method not in self.attitudes:
            self.attitudes[method] = 2.0 + 4.0 * float(quality) + float(self.rng.normal(0.0, self.params.attitude_sd))
        return self.attitudes[method]

    def _offset(self, method: str, scale: str) -> float:
        if (method, scale) not in self._offsets:
            self._offsets[(method, scale)] = float(self.rng.normal(0.0, SCALE_OFFSET_SD))
        return self._offsets[(method, scale)]

    def answers(self, method: str, items: Sequence[tuple[str, str, str]], reverse: Mapping[str, bool]) -> dict[str, int]:
        """Answers 1..7 to `items` ((item id, text, scale)); `reverse[item id]` marks negative items."""
        if method not in self.attitudes:
            raise RuntimeError(f"no attitude formed towards {method!r} yet")
        out = {}
        for item_id, _text, scale in items:
            x = self.attitudes[method] + self._offset(method, scale) + self.rng.normal(0.0, self.params.item_noise)
            x = 8.0 - x if reverse.get(item_id, False) else x
            out[item_id] = int(np.clip(np.rint(x), 1, 7))
        return out

    def preferred(self, methods: Sequence[str]) -> str:
        """The method with the higher attitude on the Prefer scale (offsets drawn if needed)."""
        return max(methods, key=lambda m: self.attitudes.get(m, 4.0) + self._offset(m, "prefer"))
