"""Score an achieved style against a target: error (style units) and the tolerance check."""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from db.values import Outcome


def score_style(
    task: str,
    achieved: Sequence[float],
    target: Sequence[float],
    tolerance: Sequence[float],
    task_error: Optional[float] = None,
) -> Outcome:
    """Error = Euclidean distance in the style units (driving (km/h, ft); robot |cm|). Within =
    every dimension's absolute difference ≤ its tolerance (`study.domain.StyleDim.tolerance`).
    ValueError when the achieved, target and tolerance tuples differ in length."""
    a = np.asarray(achieved, dtype=np.float64).reshape(-1)
    t = np.asarray(target, dtype=np.float64).reshape(-1)
    tol = np.asarray(tolerance, dtype=np.float64).reshape(-1)
    if not a.shape == t.shape == tol.shape:
        raise ValueError(f"achieved {tuple(a)}, target {tuple(t)} and tolerance {tuple(tol)} differ in length")
    within = bool(np.all(np.abs(a - t) <= tol + 1e-9))
    return Outcome(task=task, style=tuple(float(x) for x in a), error=float(np.linalg.norm(a - t)),
                   within=within, task_error=task_error)


def summary_error(outcomes: Sequence[Outcome]) -> Optional[float]:
    """The attempt's style error: the mean of its tasks' errors (None without outcomes)."""
    return float(np.mean([o.error for o in outcomes])) if outcomes else None


def summary_task_error(outcomes: Sequence[Outcome]) -> Optional[float]:
    """The attempt's task error: the mean of the tasks' task errors that exist (None if none)."""
    errors = [o.task_error for o in outcomes if o.task_error is not None]
    return float(np.mean(errors)) if errors else None
