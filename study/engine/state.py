"""Read a session's whole state from the database into plain values (one short read transaction)."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from typing import Any, Optional

from sqlalchemy import select
from sqlalchemy.engine import Engine
from sqlalchemy.orm import selectinload

from db import models as m
from db.session import session_scope

# event kinds that mark progress through the fixed pages
CONSENT_EVENT = "consent_accepted"
INSTRUCTIONS_EVENT = "instructions_finished"


@dataclass(frozen=True)
class OutcomeState:
    task: str
    style: tuple[float, ...]
    error: float
    task_error: Optional[float]
    within: bool


@dataclass(frozen=True)
class AttemptState:
    id: int
    number: int
    kind: str
    is_real: bool
    task: Optional[str]
    latent: tuple[Optional[float], Optional[float]]
    query: tuple[Optional[int], Optional[int]]
    choice: Optional[int]
    success: Optional[bool]
    style_error: Optional[float]
    task_error: Optional[float]
    action_key: Optional[str]
    details: Optional[dict[str, Any]]
    outcomes: tuple[OutcomeState, ...]
    target_id: int = 0


@dataclass(frozen=True)
class TargetState:
    id: int
    index: int
    task: Optional[str]
    style: tuple[float, ...]
    tolerance: tuple[float, ...]
    limit: Optional[int]
    preview_allowed: bool
    status: str
    attempts: tuple[AttemptState, ...]

    @property
    def real_attempts(self) -> int:
        return sum(1 for a in self.attempts if a.is_real)

    @property
    def previews(self) -> int:
        return sum(1 for a in self.attempts if not a.is_real)


@dataclass(frozen=True)
class BlockState:
    id: int
    method: str
    position: int
    kind: str
    started_at: dt.datetime
    ended_at: Optional[dt.datetime]
    skipped: bool
    targets: tuple[TargetState, ...]


@dataclass(frozen=True)
class SessionState:
    id: int
    study_id: str
    code: str
    status: str
    condition_order: tuple[str, ...]
    seed: int
    current_step: Optional[str]
    withdrawn: bool
    events: frozenset[str]
    blocks: dict[tuple[str, str], BlockState] = field(default_factory=dict)
    questionnaires: frozenset[str] = frozenset()
    open_answers: frozenset[tuple[str, str]] = frozenset()


def _styles(a: Optional[float], b: Optional[float]) -> tuple[float, ...]:
    return tuple(float(v) for v in (a, b) if v is not None)


def _attempt(row: m.Attempt) -> AttemptState:
    outs = tuple(
        OutcomeState(o.task, _styles(o.achieved_style_1, o.achieved_style_2), o.style_error, o.task_error, bool(o.within_tolerance))
        for o in sorted(row.outcomes, key=lambda o: o.id)
    )
    return AttemptState(
        row.id, row.number, row.kind, bool(row.is_real), row.task, (row.latent_1, row.latent_2),
        (row.query_a, row.query_b), row.choice, row.success, row.style_error, row.task_error,
        row.action_key, row.details, outs, row.target_id,
    )


def find_session_id(engine: Engine, token: str) -> Optional[int]:
    """The id of the session with participant token `token`, or None."""
    with session_scope(engine, read_only=True) as s:
        return s.scalar(select(m.Session.id).where(m.Session.token == token))


def find_attempt(engine: Engine, action_key: str) -> Optional[AttemptState]:
    """The attempt recorded with `action_key`, or None."""
    with session_scope(engine, read_only=True) as s:
        row = s.scalar(select(m.Attempt).where(m.Attempt.action_key == action_key))
        return None if row is None else _attempt(row)


def load_state(engine: Engine, session_id: int) -> SessionState:
    """Everything the engine needs to know about one session, read in one transaction."""
    with session_scope(engine, read_only=True) as s:
        row = s.get(m.Session, session_id)
        if row is None:
            raise LookupError(f"session {session_id} no longer exists")
        events = s.scalars(select(m.Event.kind).where(m.Event.session_id == session_id)).all()
        blocks: dict[tuple[str, str], BlockState] = {}
        # one query per level (blocks, targets, attempts, outcomes) instead of one per row
        eager = selectinload(m.Block.targets).selectinload(m.Target.attempts).selectinload(m.Attempt.outcomes)
        for b in s.scalars(select(m.Block).where(m.Block.session_id == session_id).options(eager)):
            targets = tuple(
                TargetState(
                    t.id, t.index, t.task, _styles(t.target_style_1, t.target_style_2),
                    _styles(t.tolerance_1, t.tolerance_2), t.attempt_limit, bool(t.preview_allowed),
                    t.status, tuple(_attempt(a) for a in sorted(t.attempts, key=lambda a: a.number)),
                )
                for t in sorted(b.targets, key=lambda t: t.index)
            )
            blocks[(b.method, b.kind)] = BlockState(b.id, b.method, b.position, b.kind, b.started_at, b.ended_at, bool(b.skipped), targets)
        q = s.scalars(select(m.QuestionnaireAnswer.method).where(m.QuestionnaireAnswer.session_id == session_id)).all()
        o = s.execute(select(m.OpenAnswer.method, m.OpenAnswer.question_id).where(m.OpenAnswer.session_id == session_id)).all()
        return SessionState(
            id=row.id, study_id=row.study_id, code=row.participant.code, status=row.status,
            condition_order=tuple(row.condition_order), seed=int(row.seed or 0),
            current_step=row.current_step, withdrawn=bool(row.participant.withdrawn),
            events=frozenset(events), blocks=blocks, questionnaires=frozenset(q),
            open_answers=frozenset((a, b) for a, b in o),
        )
