"""Decoded quality of a prepared study model (`study.models.quality`), through the app's mapping."""

from __future__ import annotations

import numpy as np

from study.engine.resources import LoadedModel
from study.models.quality import decoded_quality, quality_summary


class LinearModel:
    """A 1-D 'model' whose decoded trajectory holds its style in cm (task k adds offset[k])."""

    n_tasks, style_dim = 2, 1

    def __init__(self, offsets: tuple[float, float]) -> None:
        self.offsets = offsets

    def decode(self, z: np.ndarray, task: int | None = None) -> np.ndarray:
        cm = 30.0 + 10.0 * float(np.asarray(z).reshape(-1)[0])
        return np.stack([np.full((4, 1), cm + off) for off in self.offsets])


def _quality(offsets: tuple[float, float]) -> dict:
    loaded = LoadedModel(LinearModel(offsets), {"a": 0, "b": 1}, np.array([-1.0]), np.array([1.0]))
    m = decoded_quality(loaded, ("a", "b"), lambda states, task: float(states[0, 0]), (20.0,), (40.0,), "robot")
    return quality_summary(m)


def test_a_consistent_model_has_no_warnings() -> None:
    q = _quality((0.0, 1.5))  # within the robot's 2 cm
    assert q["agreement"] == 1.0 and q["out_of_range"] == 0.0 and q["warnings"] == []
    assert q["spread_median"] == [1.5]


def test_a_model_whose_tasks_disagree_is_flagged_with_the_reasons() -> None:
    q = _quality((0.0, 8.0))  # 8 cm apart, and 48 cm at the top of the slider
    assert q["agreement"] == 0.0
    assert any("give the same style in every task" in w for w in q["warnings"])
    assert any("outside the demonstrated range" in w for w in q["warnings"])
