"""Typed values the engine returns: where the participant is (Step) and what an action did.

An attempt is the one `db.values.Attempt` value (with its `db.values.Outcome`s): a target's
history lists them, an `AttemptResult` wraps the one just recorded.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from db.values import Attempt, Outcome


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
    history: tuple[Attempt, ...]
    # attempts on the block's earlier targets (previous clicks stay visible across targets)
    earlier: tuple[Attempt, ...] = ()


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
    """What one recorded action achieved (already committed when returned): the stored `attempt`,
    the target's status after it, the decoded/executed trajectories per task (empty for a
    duplicate) and whether the action key had been recorded before (nothing new written)."""

    attempt: Attempt
    target_status: str
    trajectories: dict[str, np.ndarray] = field(default_factory=dict)
    duplicate: bool = False

    @property
    def attempt_id(self) -> int:
        return int(self.attempt.id)

    @property
    def number(self) -> int:
        return int(self.attempt.number)

    @property
    def kind(self) -> str:
        return self.attempt.kind

    @property
    def is_real(self) -> bool:
        return self.attempt.is_real

    @property
    def latent(self) -> tuple[Optional[float], ...]:
        return self.attempt.latent

    @property
    def query(self) -> tuple[Optional[int], Optional[int]]:
        return self.attempt.query

    @property
    def choice(self) -> Optional[int]:
        return self.attempt.choice

    @property
    def outcomes(self) -> tuple[Outcome, ...]:
        return self.attempt.outcomes

    @property
    def success(self) -> bool:
        return bool(self.attempt.success)

    @property
    def style_error(self) -> Optional[float]:
        return self.attempt.style_error

    @property
    def task_error(self) -> Optional[float]:
        return self.attempt.task_error

    @property
    def details(self) -> Optional[dict[str, Any]]:
        """e.g. {"refused": message} when the motion could not be performed."""
        return self.attempt.details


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
