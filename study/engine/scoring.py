"""Score an achieved style against a target: error (style units) and the tolerance check."""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from db.values import Outcome

# Slack for float noise in the tolerance check: |achieved - target| <= tolerance + TOL_EPS.
TOL_EPS = 1e-9


def within_dim(achieved: float, target: float, tolerance: float) -> bool:
    """One style dimension's tolerance check on the values as given (unrounded in scoring; the
    app calls it on rounded values to know whether a display would contradict the verdict)."""
    return bool(abs(float(achieved) - float(target)) <= float(tolerance) + TOL_EPS)


def dimension_checks(achieved: Sequence[float], target: Sequence[float], tolerance: Sequence[float]) -> tuple[bool, ...]:
    """Per style dimension, whether the unrounded achieved value is within tolerance of the target
    (the same rule as `score_style`'s `within`, which is their conjunction). ValueError on
    tuples of different lengths."""
    if not len(achieved) == len(target) == len(tolerance):
        raise ValueError(f"achieved {tuple(achieved)}, target {tuple(target)} and tolerance {tuple(tolerance)} differ in length")
    return tuple(within_dim(a, t, tol) for a, t, tol in zip(achieved, target, tolerance))


def score_style(
    task: str,
    achieved: Sequence[float],
    target: Sequence[float],
    tolerance: Sequence[float],
    task_error: Optional[float] = None,
) -> Outcome:
    """Error = Euclidean distance in the style units (driving (km/h, ft); robot |cm|). Within =
    every dimension's absolute difference ≤ its tolerance, on unrounded values (`study.domain.StyleDim.tolerance`).
    ValueError when the achieved, target and tolerance tuples differ in length."""
    a = np.asarray(achieved, dtype=np.float64).reshape(-1)
    t = np.asarray(target, dtype=np.float64).reshape(-1)
    tol = np.asarray(tolerance, dtype=np.float64).reshape(-1)
    if not a.shape == t.shape == tol.shape:
        raise ValueError(f"achieved {tuple(a)}, target {tuple(t)} and tolerance {tuple(tol)} differ in length")
    within = all(dimension_checks(a, t, tol))
    return Outcome(task=task, style=tuple(float(x) for x in a), error=float(np.linalg.norm(a - t)),
                   within=within, task_error=task_error)


def summary_error(outcomes: Sequence[Outcome]) -> Optional[float]:
    """The attempt's style error: the mean of its tasks' errors (None without outcomes)."""
    return float(np.mean([o.error for o in outcomes])) if outcomes else None


def summary_task_error(outcomes: Sequence[Outcome]) -> Optional[float]:
    """The attempt's task error: the mean of the tasks' task errors that exist (None if none)."""
    errors = [o.task_error for o in outcomes if o.task_error is not None]
    return float(np.mean(errors)) if errors else None
