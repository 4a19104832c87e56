"""Score an achieved style against a target: error (style units) and the tolerance check."""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from study.engine.steps import TaskOutcome


def score_style(
    task: str,
    achieved: Sequence[float],
    target: Sequence[float],
    tolerance: Sequence[float],
    task_error: Optional[float] = None,
) -> TaskOutcome:
    """Driving: error = Euclidean distance in (km/h, ft); robot: |cm|. Within = every dimension's
    absolute difference ≤ its tolerance."""
    a = np.asarray(achieved, dtype=np.float64)
    t = np.asarray(target, dtype=np.float64)
    diff = np.abs(a - t)
    within = bool(np.all(diff <= np.asarray(tolerance, dtype=np.float64) + 1e-9))
    return TaskOutcome(task, tuple(float(x) for x in a), float(np.linalg.norm(a - t)), within, task_error)


def summary_error(outcomes: Sequence[TaskOutcome]) -> Optional[float]:
    """The attempt's style error: the mean of its tasks' errors (None without outcomes)."""
    return float(np.mean([o.error for o in outcomes])) if outcomes else None
