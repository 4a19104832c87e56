"""Repository functions: every write runs in its own short committed transaction.

Bad input raises ValueError with a one-line message, before anything is written. Transient
database contention (SQLite lock waits beyond the busy timeout, PostgreSQL serialization failures,
unique races between concurrent writers) is retried a bounded number of times by
`db.session.run_write`; each write function re-reads what it decides on, so a retry is safe.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import secrets
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Optional

from sqlalchemy import Engine, delete, func, select
from sqlalchemy.orm import Session as OrmSession
from sqlalchemy.orm import selectinload

from db import validation as v
from db.counterbalance import assign_order_index, condition_orders
from db.models import (
    Attempt,
    AttemptOutcome,
    Block,
    Event,
    OpenAnswer,
    Participant,
    QuestionnaireAnswer,
    Session,
    Study,
    Target,
    utcnow,
)
from db.session import run_write, session_scope

SESSION_STATUSES = ("registered", "in_progress", "completed", "withdrawn")
BLOCK_KINDS = ("practice", "test")
TARGET_END_STATUSES = ("succeeded", "exhausted")
ATTEMPT_KINDS = ("click", "slider", "preview", "query")
_MAX_SEED = 2**31 - 1


@dataclass(frozen=True)
class RegisteredSession:
    """What `register_participant` created: ids, the counterbalanced order and the resume token."""

    participant_id: int
    session_id: int
    code: str
    study_id: str
    condition_order: list[str]
    order_index: int
    token: str
    seed: int
    enrollment_index: int = 0


@dataclass(frozen=True)
class OutcomeIn:
    """The achieved style of an attempt in one task (units of `db.models`: km/h & ft, or cm)."""

    task: str
    style_1: float
    style_2: Optional[float]
    style_error: float
    task_error: Optional[float]
    within_tolerance: bool


@dataclass(frozen=True)
class AttemptRecord:
    """A recorded attempt. `duplicate` is True when `action_key` had been recorded before."""

    attempt_id: int
    target_id: int
    number: int
    kind: str
    is_real: bool
    real_attempts: int  # real attempts on the target so far, this one included
    success: Optional[bool]
    acted_at: dt.datetime
    duplicate: bool = False
    outcomes: list[OutcomeIn] = field(default_factory=list)


def derive_seed(study_id: str, code: str) -> int:
    """The default session seed: a stable hash of (study, code) in 0..2**31-1.

    The seed controls the session's random draws (target styles, unlabeled demo picks) in the
    engine; deriving it from the code makes a re-registered participant get the same draws.
    """
    digest = hashlib.sha256(f"{study_id}:{code}".encode()).digest()
    return int.from_bytes(digest[:4], "big") & _MAX_SEED


# --------------------------------------------------------------------------- studies, people


def ensure_study(engine: Engine, study_id: str, title: str, conditions: Sequence[str]) -> str:
    """Create the study if missing (or update its title); returns the id.

    Changing the conditions of a study that already has sessions is refused: it would break
    the counterbalancing of the participants enrolled so far.
    """
    v.identifier(study_id, "study id")
    conds = list(conditions)
    condition_orders(conds)  # validates
    if not isinstance(title, str) or not title.strip():
        raise ValueError("study title must be a non-empty string")

    def write(s: OrmSession) -> str:
        study = s.get(Study, study_id, with_for_update=True)
        if study is None:
            s.add(Study(id=study_id, title=title, conditions=conds))
            return study_id
        if list(study.conditions) != conds:
            enrolled = s.scalar(select(func.count()).where(Session.study_id == study_id))
            if enrolled:
                raise ValueError(
                    f"study {study_id!r} already has {enrolled} session(s) with conditions "
                    f"{study.conditions}; refusing to change them to {conds}"
                )
            study.conditions = conds
        study.title = title
        return study_id

    return run_write(engine, write)


def register_participant(
    engine: Engine,
    code: str,
    study_id: str,
    conditions: Optional[Sequence[str]] = None,
    seed: Optional[int] = None,
    simulated: bool = False,
) -> RegisteredSession:
    """Enroll a new pseudonymous participant in a study and assign a counterbalanced order.

    The study must exist (`ensure_study`) unless `conditions` is given, which creates it. The
    order is the one least used among participants still taking part (`db.counterbalance`).
    `seed` defaults to `derive_seed(study_id, code)`.
    """
    v.participant_code(code)
    v.identifier(study_id, "study id")
    conds = None if conditions is None else list(conditions)
    if conds is not None:
        condition_orders(conds)
    seed = derive_seed(study_id, code) if seed is None else v.integer(seed, "seed", minimum=0)
    if seed > _MAX_SEED:
        raise ValueError(f"seed must be <= {_MAX_SEED}, got {seed}")
    v.flag(simulated, "simulated")

    def write(s: OrmSession) -> RegisteredSession:
        # the study row lock serialises concurrent enrollments (PostgreSQL; SQLite locks the file)
        study = s.get(Study, study_id, with_for_update=True)
        if study is None:
            if conds is None:
                known = s.scalars(select(Study.id).order_by(Study.id)).all()
                raise ValueError(
                    f"unknown study {study_id!r}; studies in the database: "
                    f"{', '.join(known) or '(none)'}"
                )
            study = Study(id=study_id, title=study_id, conditions=conds)
            s.add(study)
            s.flush()
        elif conds is not None and list(study.conditions) != conds:
            raise ValueError(
                f"study {study_id!r} has conditions {study.conditions}, not {conds}"
            )
        existing = s.scalar(select(Participant).where(Participant.code == code))
        if existing is not None:
            raise ValueError(f"participant code {code!r} already exists")
        orders = condition_orders(list(study.conditions))
        active = s.scalars(
            select(Session.order_index)
            .join(Participant)
            .where(
                Session.study_id == study_id,
                Participant.withdrawn.is_(False),
                Session.status != "withdrawn",
            )
        ).all()
        order_index = assign_order_index(list(active), len(orders))
        last = s.scalar(select(func.max(Session.enrollment_index)).where(Session.study_id == study_id))
        participant = Participant(code=code)
        session = Session(
            participant=participant,
            study_id=study_id,
            enrollment_index=0 if last is None else last + 1,
            order_index=order_index,
            condition_order=orders[order_index],
            token=secrets.token_urlsafe(24),
            seed=seed,
            simulated=bool(simulated),
        )
        s.add_all([participant, session])
        s.flush()
        return RegisteredSession(
            participant_id=participant.id,
            session_id=session.id,
            code=code,
            study_id=study_id,
            condition_order=list(session.condition_order),
            order_index=order_index,
            token=session.token,
            seed=seed,
            enrollment_index=session.enrollment_index,
        )

    return run_write(engine, write)


def _participant(s: OrmSession, code: str) -> Participant:
    participant = s.scalar(select(Participant).where(Participant.code == code))
    if participant is None:
        raise ValueError(f"unknown participant code {code!r}")
    return participant


def withdraw_participant(engine: Engine, code: str) -> None:
    """Mark a participant withdrawn (rows kept for the audit trail; excluded from balancing)."""
    v.participant_code(code)

    def write(s: OrmSession) -> None:
        participant = _participant(s, code)
        now = utcnow()
        if not participant.withdrawn:
            participant.withdrawn = True
            participant.withdrawn_at = now
        for session in participant.sessions:
            if session.status != "withdrawn":
                session.status = "withdrawn"
                session.ended_at = session.ended_at or now
                s.add(Event(session_id=session.id, kind="withdraw", message=code))

    run_write(engine, write)


def delete_participant(engine: Engine, code: str) -> None:
    """Delete a participant and everything recorded for them (sessions cascade)."""
    v.participant_code(code)

    def write(s: OrmSession) -> None:
        participant = _participant(s, code)
        n_sessions = len(participant.sessions)
        s.expunge(participant)
        s.execute(delete(Participant).where(Participant.id == participant.id))
        s.add(Event(kind="participant_deleted", payload={"code": code, "sessions": n_sessions}))

    run_write(engine, write)


# --------------------------------------------------------------------------- sessions


def _session(s: OrmSession, session_id: int) -> Session:
    session = s.get(Session, v.integer(session_id, "session_id"))
    if session is None:
        raise ValueError(f"unknown session id {session_id}")
    return session


def get_session_by_token(engine: Engine, token: str) -> Optional[Session]:
    """The session behind a participant link's token (participant and study loaded), or None."""
    if not isinstance(token, str) or not token:
        return None
    with session_scope(engine, read_only=True) as s:
        return s.scalar(
            select(Session)
            .options(selectinload(Session.participant), selectinload(Session.study))
            .where(Session.token == token)
        )


def find_session(engine: Engine, code: str, study_id: str) -> Session:
    """The session of participant `code` in `study_id` (participant and study loaded).

    ValueError if the code or its enrollment in that study is unknown.
    """
    with session_scope(engine, read_only=True) as s:
        participant = _participant(s, v.participant_code(code))
        session = s.scalar(
            select(Session)
            .options(selectinload(Session.participant), selectinload(Session.study))
            .where(Session.participant_id == participant.id, Session.study_id == study_id)
        )
    if session is None:
        raise ValueError(f"participant {code!r} is not enrolled in study {study_id!r}")
    return session


def list_sessions(engine: Engine, study_id: Optional[str] = None) -> list[Session]:
    """Every session (optionally of one study) with participant and study loaded, by enrollment."""
    query = select(Session).options(selectinload(Session.participant), selectinload(Session.study))
    if study_id is not None:
        query = query.where(Session.study_id == study_id)
    with session_scope(engine, read_only=True) as s:
        return list(s.scalars(query.order_by(Session.study_id, Session.enrollment_index)))


def set_session_status(engine: Engine, session_id: int, status: str) -> None:
    """Set a session's status; stamps `started_at` (in_progress) and `ended_at` (completed/withdrawn)."""
    v.one_of(status, SESSION_STATUSES, "session status")

    def write(s: OrmSession) -> None:
        session = _session(s, session_id)
        session.status = status
        now = utcnow()
        if status == "in_progress" and session.started_at is None:
            session.started_at = now
        if status in ("completed", "withdrawn") and session.ended_at is None:
            session.ended_at = now

    run_write(engine, write)


def set_current_step(engine: Engine, session_id: int, step: str) -> None:
    """Remember where the participant is (an engine-defined step id, at most 200 characters)."""
    if not isinstance(step, str) or not step or len(step) > 200:
        raise ValueError(f"step must be a non-empty string of at most 200 characters, got {step!r}")

    def write(s: OrmSession) -> None:
        _session(s, session_id).current_step = step

    run_write(engine, write)


# --------------------------------------------------------------------------- blocks, targets


def start_block(engine: Engine, session_id: int, method: str, position: int, kind: str) -> int:
    """The block of (session, method, kind), created if new; returns its id (idempotent)."""
    v.one_of(kind, BLOCK_KINDS, "block kind")
    v.integer(position, "position", minimum=0)
    v.identifier(method, "method")

    def write(s: OrmSession) -> int:
        session = _session(s, session_id)
        if method not in session.condition_order:
            raise ValueError(
                f"method {method!r} is not a condition of session {session_id} "
                f"({', '.join(session.condition_order)})"
            )
        block_id = s.scalar(
            select(Block.id).where(
                Block.session_id == session_id, Block.method == method, Block.kind == kind
            )
        )
        if block_id is not None:
            return block_id
        block = Block(session_id=session_id, method=method, position=int(position), kind=kind)
        s.add(block)
        s.flush()
        return block.id

    return run_write(engine, write)


def finish_block(engine: Engine, block_id: int, skipped: bool = False) -> None:
    """Stamp a block's end (kept if already set); `skipped` marks practice skipped by the experimenter."""
    v.flag(skipped, "skipped")

    def write(s: OrmSession) -> None:
        block = s.get(Block, v.integer(block_id, "block_id"))
        if block is None:
            raise ValueError(f"unknown block id {block_id}")
        block.ended_at = block.ended_at or utcnow()
        block.skipped = bool(skipped) or block.skipped

    run_write(engine, write)


def add_target(
    engine: Engine,
    block_id: int,
    index: int,
    task: Optional[str],
    style_1: float,
    style_2: Optional[float],
    tol_1: float,
    tol_2: Optional[float],
    attempt_limit: Optional[int],
    preview_allowed: bool,
) -> int:
    """The target `index` of a block, created if new; returns its id (idempotent on (block, index)).

    Styles and tolerances are in the task's units (driving km/h & ft, robot cm);
    `attempt_limit` counts real attempts (None: no limit).
    """
    v.integer(index, "target index", minimum=0)
    if task is not None:
        v.identifier(task, "task")
    values = dict(
        task=task,
        target_style_1=v.number(style_1, "style_1", optional=False),
        target_style_2=v.number(style_2, "style_2"),
        tolerance_1=v.number(tol_1, "tol_1", optional=False, positive=True),
        tolerance_2=v.number(tol_2, "tol_2", positive=True),
        attempt_limit=v.integer(attempt_limit, "attempt_limit", minimum=1, optional=True),
        preview_allowed=v.flag(preview_allowed, "preview_allowed"),
    )

    def write(s: OrmSession) -> int:
        if s.get(Block, v.integer(block_id, "block_id")) is None:
            raise ValueError(f"unknown block id {block_id}")
        target_id = s.scalar(
            select(Target.id).where(Target.block_id == block_id, Target.index == index)
        )
        if target_id is not None:
            return target_id
        target = Target(block_id=block_id, index=int(index), **values)
        s.add(target)
        s.flush()
        return target.id

    return run_write(engine, write)


def finish_target(engine: Engine, target_id: int, status: str) -> None:
    """Close a target as "succeeded" or "exhausted" (repeating the same status is a no-op)."""
    v.one_of(status, TARGET_END_STATUSES, "target status")

    def write(s: OrmSession) -> None:
        target = _open_target(s, target_id, allow_status=status)
        if target.status != status:
            target.status = status
            target.finished_at = utcnow()

    run_write(engine, write)


def _open_target(s: OrmSession, target_id: int, allow_status: str = "open") -> Target:
    """The target row, locked for update; ValueError if unknown or finished otherwise."""
    target = s.get(Target, v.integer(target_id, "target_id"), with_for_update=True)
    if target is None:
        raise ValueError(f"unknown target id {target_id}")
    if target.status not in ("open", allow_status):
        raise ValueError(f"target {target_id} is already finished ({target.status})")
    return target


def get_target(engine: Engine, target_id: int) -> Optional[Target]:
    """A target row (detached) or None."""
    with session_scope(engine, read_only=True) as s:
        return s.get(Target, target_id)


def list_blocks(engine: Engine, session_id: int) -> list[Block]:
    """A session's blocks in the order they were started."""
    with session_scope(engine, read_only=True) as s:
        return list(s.scalars(select(Block).where(Block.session_id == session_id).order_by(Block.id)))


def list_targets(engine: Engine, block_id: int) -> list[Target]:
    """A block's targets by index."""
    with session_scope(engine, read_only=True) as s:
        return list(
            s.scalars(select(Target).where(Target.block_id == block_id).order_by(Target.index))
        )


def list_attempts(engine: Engine, target_id: int) -> list[Attempt]:
    """A target's attempts by number, with their outcomes loaded."""
    with session_scope(engine, read_only=True) as s:
        return list(
            s.scalars(
                select(Attempt)
                .options(selectinload(Attempt.outcomes))
                .where(Attempt.target_id == target_id)
                .order_by(Attempt.number)
            )
        )


# --------------------------------------------------------------------------- attempts


def _outcome(item: OutcomeIn | Mapping[str, Any]) -> OutcomeIn:
    if isinstance(item, Mapping):
        try:
            item = OutcomeIn(**item)
        except TypeError as exc:
            raise ValueError(f"bad outcome {dict(item)!r}: {exc}") from None
    if not isinstance(item, OutcomeIn):
        raise ValueError(f"outcomes must be OutcomeIn or mappings, got {type(item).__name__}")
    v.identifier(item.task, "outcome task")
    return OutcomeIn(
        task=item.task,
        style_1=v.number(item.style_1, "outcome style_1", optional=False),
        style_2=v.number(item.style_2, "outcome style_2"),
        style_error=v.number(item.style_error, "outcome style_error", optional=False),
        task_error=v.number(item.task_error, "outcome task_error"),
        within_tolerance=v.flag(item.within_tolerance, "outcome within_tolerance"),
    )


def _pair(value: Any, what: str) -> tuple[Any, Any]:
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ValueError(f"{what} must be a pair (first, second), got {value!r}")
    return value[0], value[1]


def _record(row: Attempt, real_attempts: int, duplicate: bool) -> AttemptRecord:
    return AttemptRecord(
        attempt_id=row.id,
        target_id=row.target_id,
        number=row.number,
        kind=row.kind,
        is_real=row.is_real,
        real_attempts=real_attempts,
        success=row.success,
        acted_at=row.acted_at,
        duplicate=duplicate,
        outcomes=[
            OutcomeIn(o.task, o.achieved_style_1, o.achieved_style_2, o.style_error,
                      o.task_error, o.within_tolerance)
            for o in row.outcomes
        ],
    )


def _real_count(s: OrmSession, target_id: int) -> int:
    return s.scalar(
        select(func.count()).where(Attempt.target_id == target_id, Attempt.is_real.is_(True))
    )


def record_attempt(
    engine: Engine,
    target_id: int,
    kind: str,
    is_real: bool,
    *,
    task: Optional[str] = None,
    latent: Sequence[Optional[float]] = (None, None),
    query: Sequence[Optional[int]] = (None, None),
    choice: Optional[int] = None,
    outcomes: Sequence[OutcomeIn | Mapping[str, Any]] = (),
    style_error: Optional[float] = None,
    task_error: Optional[float] = None,
    success: Optional[bool] = None,
    shown_at: Optional[dt.datetime] = None,
    decision_time_ms: Optional[float] = None,
    action_key: Optional[str] = None,
    details: Optional[dict[str, Any]] = None,
) -> AttemptRecord:
    """Record one attempt on an open target, numbered 1, 2, ... within the target.

    `kind` is click | slider | preview (need `latent[0]`) or query (needs both `query` indices
    and `choice` 0/1). Real attempts beyond the target's `attempt_limit` are refused. With an
    `action_key` recorded before, the earlier row is returned unchanged (`duplicate=True`).
    """
    v.one_of(kind, ATTEMPT_KINDS, "attempt kind")
    v.flag(is_real, "is_real")
    if task is not None:
        v.identifier(task, "task")
    lat_1, lat_2 = _pair(latent, "latent")
    lat_1, lat_2 = v.number(lat_1, "latent[0]"), v.number(lat_2, "latent[1]")
    q_a, q_b = _pair(query, "query")
    q_a = v.integer(q_a, "query[0]", minimum=0, optional=True)
    q_b = v.integer(q_b, "query[1]", minimum=0, optional=True)
    choice = v.integer(choice, "choice", minimum=0, optional=True)
    if choice is not None and choice > 1:
        raise ValueError(f"choice must be 0 (first preferred) or 1 (second), got {choice}")
    if kind == "query" and (q_a is None or q_b is None or choice is None):
        raise ValueError("a query attempt needs both query indices and the choice")
    if kind != "query" and lat_1 is None:
        raise ValueError(f"a {kind} attempt needs the latent point (latent[0] at least)")
    outs = [_outcome(o) for o in outcomes]
    tasks = [o.task for o in outs]
    if len(set(tasks)) != len(tasks):
        raise ValueError(f"outcomes repeat a task: {tasks}")
    if shown_at is not None and not isinstance(shown_at, dt.datetime):
        raise ValueError(f"shown_at must be a datetime (UTC), got {shown_at!r}")
    if action_key is not None and (not isinstance(action_key, str) or not 0 < len(action_key) <= 128):
        raise ValueError("action_key must be a string of 1-128 characters")
    if details is not None:
        _check_json(details, "details")
    values = dict(
        kind=kind, is_real=bool(is_real), task=task, latent_1=lat_1, latent_2=lat_2,
        query_a=q_a, query_b=q_b, choice=choice,
        style_error=v.number(style_error, "style_error"),
        task_error=v.number(task_error, "task_error"),
        success=v.flag(success, "success", optional=True),
        shown_at=shown_at,
        decision_time_ms=v.number(decision_time_ms, "decision_time_ms"),
        action_key=action_key, details=details,
    )

    def write(s: OrmSession) -> AttemptRecord:
        if action_key is not None:
            earlier = s.scalar(
                select(Attempt).options(selectinload(Attempt.outcomes))
                .where(Attempt.action_key == action_key)
            )
            if earlier is not None:
                if earlier.target_id != target_id:
                    raise ValueError(
                        f"action_key {action_key!r} was already used on target {earlier.target_id}"
                    )
                return _record(earlier, _real_count(s, earlier.target_id), duplicate=True)
        target = _open_target(s, target_id)
        last, real = s.execute(
            select(func.max(Attempt.number), func.count().filter(Attempt.is_real.is_(True)))
            .where(Attempt.target_id == target.id)
        ).one()
        if is_real and target.attempt_limit is not None and real >= target.attempt_limit:
            raise ValueError(
                f"target {target_id} has used all {target.attempt_limit} real attempts"
            )
        row = Attempt(target_id=target.id, number=(last or 0) + 1, **values)
        row.outcomes = [
            AttemptOutcome(task=o.task, achieved_style_1=o.style_1, achieved_style_2=o.style_2,
                           style_error=o.style_error, task_error=o.task_error,
                           within_tolerance=o.within_tolerance)
            for o in outs
        ]
        s.add(row)
        s.flush()
        return _record(row, real + int(bool(is_real)), duplicate=False)

    return run_write(engine, write)


# --------------------------------------------------------------------------- answers, events


def _check_json(value: Any, what: str) -> None:
    try:
        json.dumps(value, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be JSON-serialisable: {exc}") from None


def save_questionnaire(
    engine: Engine,
    session_id: int,
    method: str,
    answers: Mapping[str, int],
    scales: Mapping[str, Optional[str]],
) -> int:
    """Store Likert answers (1–7, as given) for one method; re-submitting overwrites. Returns the count.

    Every value is checked before anything is written: one bad value stores nothing.
    """
    v.identifier(method, "method")
    if not isinstance(answers, Mapping) or not answers:
        raise ValueError("answers must be a non-empty mapping item_id -> value 1-7")
    clean = {v.identifier(item, "item id"): v.likert(item, value) for item, value in answers.items()}
    for item, scale in scales.items():
        if scale is not None:
            v.identifier(scale, f"scale of {item!r}")

    def write(s: OrmSession) -> int:
        _session(s, session_id)
        existing = {
            row.item_id: row
            for row in s.scalars(
                select(QuestionnaireAnswer).where(
                    QuestionnaireAnswer.session_id == session_id,
                    QuestionnaireAnswer.method == method,
                    QuestionnaireAnswer.item_id.in_(list(clean)),
                )
            )
        }
        now = utcnow()
        for item, value in clean.items():
            row = existing.get(item)
            if row is None:
                row = QuestionnaireAnswer(session_id=session_id, method=method, item_id=item)
                s.add(row)
            row.value, row.scale, row.answered_at = value, scales.get(item), now
        return len(clean)

    return run_write(engine, write)


def save_open_answer(
    engine: Engine, session_id: int, method: str, question_id: str, text: str
) -> None:
    """Store an open-ended answer (free text, or a choice such as the preferred method)."""
    v.identifier(method, "method")
    v.identifier(question_id, "question id")
    if not isinstance(text, str):
        raise ValueError(f"answer text must be a string, got {type(text).__name__}")

    def write(s: OrmSession) -> None:
        _session(s, session_id)
        row = s.scalar(
            select(OpenAnswer).where(
                OpenAnswer.session_id == session_id,
                OpenAnswer.method == method,
                OpenAnswer.question_id == question_id,
            )
        )
        if row is None:
            row = OpenAnswer(session_id=session_id, method=method, question_id=question_id)
            s.add(row)
        row.text, row.answered_at = text, utcnow()

    run_write(engine, write)


def log_event(
    engine: Engine,
    kind: str,
    message: Optional[str] = None,
    session_id: Optional[int] = None,
    payload: Optional[dict[str, Any]] = None,
) -> int:
    """Append to the event log (page shown, error, experimenter action); returns the event id."""
    v.identifier(kind, "event kind")
    if message is not None and not isinstance(message, str):
        raise ValueError(f"event message must be a string, got {type(message).__name__}")
    if payload is not None:
        _check_json(payload, "payload")

    def write(s: OrmSession) -> int:
        if session_id is not None:
            _session(s, session_id)
        event = Event(kind=kind, message=message, session_id=session_id, payload=payload)
        s.add(event)
        s.flush()
        return event.id

    return run_write(engine, write)
