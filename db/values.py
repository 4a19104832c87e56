"""The plain, frozen values `db` reads and writes for a session: one attempt, one session state.

An attempt is modelled once: `Attempt` (with its per-task `Outcome`s) is what a caller hands to
`db.recording.record_attempt` and what `db.study_sessions.load_session_state` gives back. Styles are
tuples in the task's own units (driving: (km/h, ft); robot: (cm,)); how a tuple maps onto the
`*_1`/`*_2` columns is decided here only (`style_columns`, `style_tuple`).

Two rules of the study live here, once:
- the target-ending rule (`target_end_status`): a target ends "succeeded" on a successful attempt,
  "exhausted" when its real attempts reach the limit, else it stays "open";
- the duplicate rule (see `db.recording.record_attempt`): an action key recorded before returns the
  earlier attempt unchanged (`Recorded.duplicate`), nothing new is written.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from typing import Any, Optional, Sequence

# event kinds that mark progress through the fixed pages
CONSENT_EVENT = "consent_accepted"
INSTRUCTIONS_EVENT = "instructions_finished"
MAX_STYLE_DIM = 2  # the schema has two style columns
SESSION_STATUSES = ("registered", "in_progress", "completed", "withdrawn", "declined")
# statuses of sessions no longer taking part: not counted when balancing the orders
ENDED_WITHOUT_DATA = ("withdrawn", "declined")


def style_columns(style: Sequence[Optional[float]]) -> tuple[Optional[float], Optional[float]]:
    """A style tuple (1 or 2 values) as the (style_1, style_2) columns; ValueError otherwise."""
    values = tuple(style)
    if not 1 <= len(values) <= MAX_STYLE_DIM:
        raise ValueError(f"a style has 1 or 2 values, got {values!r}")
    return (values[0], values[1] if len(values) > 1 else None)


def style_tuple(first: Optional[float], second: Optional[float]) -> tuple[float, ...]:
    """The (style_1, style_2) columns as a style tuple (a NULL second column is left out)."""
    return tuple(float(v) for v in (first, second) if v is not None)


@dataclass(frozen=True, kw_only=True)
class Outcome:
    """The achieved style of an attempt in one task, its error against the target (style units),
    the tolerance check and (robot) the final position error in cm."""

    task: str
    style: tuple[float, ...]
    error: float
    within: bool
    task_error: Optional[float] = None


@dataclass(frozen=True, kw_only=True)
class Attempt:
    """One participant action on a target: a click, a slider execution, a preview or a query answer.

    Handed to `record_attempt` without `id`, `target_id`, `number` and `acted_at` (the database
    assigns them; `acted_at` is the `now` of the write); read back with every field set.
    Decision time: from the browser's times when both are given (`browser_acted_ms` −
    `browser_shown_ms`), else from the server's (`acted_at` − `shown_at`); `decision_time_source`
    says which. `latent` is the interface coordinate (1 or 2 values, or () for a query); `query` the pool
    indices (a, b) and `choice` 0/1 of an APReL answer.
    """

    kind: str
    is_real: bool
    task: Optional[str] = None
    latent: tuple[Optional[float], ...] = ()
    query: tuple[Optional[int], Optional[int]] = (None, None)
    choice: Optional[int] = None
    outcomes: tuple[Outcome, ...] = ()
    success: Optional[bool] = None
    style_error: Optional[float] = None
    task_error: Optional[float] = None
    shown_at: Optional[dt.datetime] = None
    decision_time_ms: Optional[float] = None
    # the browser's performance clock (Unix epoch ms on the participant's computer): when the
    # stimulus was on screen and when the participant acted; None when the page sent none
    browser_shown_ms: Optional[float] = None
    browser_acted_ms: Optional[float] = None
    decision_time_source: Optional[str] = None  # set by the database: "browser" or "server"
    action_key: Optional[str] = None
    details: Optional[dict[str, Any]] = None
    # set by the database
    id: Optional[int] = None
    target_id: Optional[int] = None
    number: Optional[int] = None
    acted_at: Optional[dt.datetime] = None


@dataclass(frozen=True, kw_only=True)
class TargetState:
    """A target with its attempts (by number). Styles and tolerances in the task's units."""

    id: int
    block_id: int
    index: int
    task: Optional[str]
    style: tuple[float, ...]
    tolerance: tuple[float, ...]
    limit: Optional[int]
    preview_allowed: bool
    status: str
    attempts: tuple[Attempt, ...] = ()
    finished_at: Optional[dt.datetime] = None

    @property
    def real_attempts(self) -> int:
        """Real attempts so far (previews excluded): what the limit counts."""
        return sum(1 for a in self.attempts if a.is_real)

    @property
    def previews(self) -> int:
        """Simulation previews so far."""
        return sum(1 for a in self.attempts if not a.is_real)


@dataclass(frozen=True, kw_only=True)
class BlockState:
    """A session's stretch with one method (practice or test) and its targets (by index)."""

    id: int
    method: str
    position: int
    kind: str
    started_at: dt.datetime
    ended_at: Optional[dt.datetime]
    skipped: bool
    targets: tuple[TargetState, ...] = ()


@dataclass(frozen=True, kw_only=True)
class SessionState:
    """Everything recorded about one session, read in one transaction (`load_session_state`)."""

    id: int
    study_id: str
    code: str
    status: str
    condition_order: tuple[str, ...]
    seed: int
    current_step: Optional[str]
    withdrawn: bool
    events: frozenset[str] = frozenset()
    blocks: tuple[BlockState, ...] = ()
    questionnaires: frozenset[str] = frozenset()
    open_answers: frozenset[tuple[str, str]] = frozenset()

    def block(self, method: str, kind: str) -> Optional[BlockState]:
        """The (method, kind) block, or None if it was not started."""
        return next((b for b in self.blocks if b.method == method and b.kind == kind), None)

    def target(self, target_id: int) -> Optional[TargetState]:
        """A target of this session by id, or None."""
        return next((t for b in self.blocks for t in b.targets if t.id == target_id), None)


@dataclass(frozen=True, kw_only=True)
class Recorded:
    """What `record_attempt` did: the attempt as stored, whether it was a duplicate (nothing new
    written), and the target's status and real-attempt count after the write."""

    attempt: Attempt
    duplicate: bool
    target_status: str
    real_attempts: int


def target_end_status(
    success: Optional[bool], real_attempts: int, limit: Optional[int], any_success: bool = False
) -> str:
    """The target-ending rule: "succeeded" if this (or an earlier) attempt succeeded, "exhausted"
    when the real attempts reached the limit, else "open"."""
    if success or any_success:
        return "succeeded"
    if limit is not None and real_attempts >= limit:
        return "exhausted"
    return "open"


@dataclass(frozen=True, kw_only=True)
class SessionInfo:
    """One enrolled session as listed (`db.study_sessions.list_sessions`): its participant's code
    and withdrawal, its order, status and times (aware UTC datetimes)."""

    id: int
    study_id: str
    code: str
    withdrawn: bool
    withdrawn_at: Optional[dt.datetime]
    enrollment_index: int
    order_index: int
    condition_order: tuple[str, ...]
    status: str
    seed: int
    simulated: bool
    current_step: Optional[str]
    created_at: dt.datetime
    started_at: Optional[dt.datetime]
    ended_at: Optional[dt.datetime]


@dataclass(frozen=True, kw_only=True)
class SessionProgress:
    """One session's progress for the experimenter console."""

    session_id: int
    code: str
    condition_order: tuple[str, ...]
    status: str
    withdrawn: bool
    current_step: Optional[str]
    real_attempts: int
    targets_done: int
    simulated: bool


@dataclass(frozen=True, kw_only=True)
class NewTarget:
    """A target to create in a block: `index` within the block, the task (None: every task at
    once), the target style and tolerance (task units), the real-attempt limit (None: none) and
    whether simulation previews are allowed."""

    index: int
    task: Optional[str]
    style: tuple[float, ...]
    tolerance: tuple[float, ...]
    limit: Optional[int]
    preview_allowed: bool
