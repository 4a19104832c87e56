"""Typed values the engine returns: where the participant is (Step) and what an action did."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np


@dataclass(frozen=True)
class TaskOutcome:
    """Achieved style in one task, its error against the target (style units) and the tolerance check."""

    task: str
    style: tuple[float, ...]
    error: float
    within: bool
    task_error: Optional[float] = None  # robot: final position error, cm


@dataclass(frozen=True)
class AttemptView:
    """A previous action on the current target, as the page lists it."""

    number: int
    kind: str
    is_real: bool
    latent: tuple[Optional[float], ...]
    query: tuple[Optional[int], Optional[int]]
    choice: Optional[int]
    outcomes: tuple[TaskOutcome, ...]
    success: Optional[bool]
    task: Optional[str] = None


@dataclass(frozen=True)
class TargetView:
    """The current target of a practice or test block."""

    target_id: int
    block_id: int
    block_kind: str
    index: int
    n_targets: Optional[int]
    interface: str
    task: Optional[str]
    style: tuple[float, ...]
    tolerance: tuple[float, ...]
    limit: Optional[int]
    real_attempts: int
    previews: int
    preview_allowed: bool
    practice_remaining_s: Optional[float]
    history: tuple[AttemptView, ...]
    # attempts on the block's earlier targets (previous clicks stay visible across targets)
    earlier: tuple[AttemptView, ...] = ()


@dataclass(frozen=True)
class Step:
    """Where the participant is; see docs/engine.md for the kinds and ids."""

    kind: str
    id: str
    method: Optional[str] = None
    position: Optional[int] = None
    label: Optional[str] = None
    target: Optional[TargetView] = None
    items: tuple[tuple[str, str, str], ...] = ()
    open_questions: tuple[tuple[str, str], ...] = ()
    choices: tuple[str, ...] = ()
    labels: tuple[str, ...] = ()


@dataclass(frozen=True)
class AttemptResult:
    """What one recorded action achieved (already committed when returned)."""

    attempt_id: int
    number: int
    kind: str
    is_real: bool
    latent: tuple[Optional[float], ...]
    query: tuple[Optional[int], Optional[int]]
    choice: Optional[int]
    outcomes: tuple[TaskOutcome, ...]
    success: bool
    style_error: Optional[float]
    task_error: Optional[float]
    target_status: str
    trajectories: dict[str, np.ndarray] = field(default_factory=dict)
    duplicate: bool = False
    details: Optional[dict] = None  # e.g. {"refused": message} when the motion could not be performed


@dataclass(frozen=True)
class Query:
    """An APReL query: pool indices a and b of the query task's pool, their states and styles."""

    target_id: int
    a: int
    b: int
    task: str
    states_a: np.ndarray
    states_b: np.ndarray
    style_a: tuple[float, float]
    style_b: tuple[float, float]
