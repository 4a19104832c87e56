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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Optional

from sqlalchemy import Engine, bindparam, delete, func, insert, select
from sqlalchemy.orm import Session as OrmSession
from sqlalchemy.orm import selectinload

from db import validation as v
from db.counterbalance import assign_order_index, condition_orders
from db.models import Attempt as AttemptRow
from db.models import (
    AttemptOutcome,
    Block,
    Event,
    OpenAnswer,
    Participant,
    QuestionnaireAnswer,
    RegisteredPlan,
    Session,
    Study,
    Target,
    as_utc,
)
from db.session import run_write, session_scope
from db.tokens import IssuedToken, hash_token, issue_token  # noqa: F401 (re-exported: one token scheme)
from db.values import (
    CONSENT_EVENT,
    Attempt,
    BlockState,
    NewTarget,
    Outcome,
    Recorded,
    SessionProgress,
    SessionState,
    TargetState,
    style_columns,
    style_tuple,
    target_end_status,
)

SESSION_STATUSES = ("registered", "in_progress", "completed", "withdrawn", "declined")
# statuses of sessions no longer taking part: not counted when balancing the orders
ENDED_WITHOUT_DATA = ("withdrawn", "declined")
BLOCK_KINDS = ("practice", "test")
TARGET_END_STATUSES = ("succeeded", "exhausted")
ATTEMPT_KINDS = ("click", "slider", "preview", "query")
_MAX_SEED = 2**31 - 1


@dataclass(frozen=True)
class RegisteredSession:
    """What `register_participant` created: ids, the counterbalanced order and the resume token.

    `token` is the clear link token: it exists only here (the database keeps its keyed hash,
    `db.tokens`), so show or hand it over now; `reissue_token` makes a new one."""

    participant_id: int
    session_id: int
    code: str
    study_id: str
    condition_order: list[str]
    order_index: int
    token: str
    seed: int
    enrollment_index: int = 0


def derive_seed(study_id: str, code: str) -> int:
    """The default session seed: a stable hash of (study, code) in 0..2**31-1.

    The seed controls the session's random draws (target styles, unlabeled demo picks) in the
    engine; deriving it from the code makes a re-registered participant get the same draws.
    """
    digest = hashlib.sha256(f"{study_id}:{code}".encode()).digest()
    return int.from_bytes(digest[:4], "big") & _MAX_SEED


def _now(now: Any) -> dt.datetime:
    """The `now` every write is stamped with: an aware datetime (naive is taken as UTC)."""
    if not isinstance(now, dt.datetime):
        raise ValueError(f"now must be a datetime (UTC), got {now!r}")
    return as_utc(now)


# --------------------------------------------------------------------------- studies, people


def ensure_study(
    engine: Engine, study_id: str, title: str, conditions: Sequence[str], *, now: dt.datetime
) -> str:
    """Create the study if missing (or update its title); returns the id.

    Changing the conditions of a study that already has sessions is refused: it would break
    the counterbalancing of the participants enrolled so far.
    """
    v.identifier(study_id, "study id")
    conds = list(conditions)
    condition_orders(conds)  # validates
    if not isinstance(title, str) or not title.strip():
        raise ValueError("study title must be a non-empty string")
    now = _now(now)

    def write(s: OrmSession) -> str:
        study = s.get(Study, study_id, with_for_update=True)
        if study is None:
            s.add(Study(id=study_id, title=title, conditions=conds, created_at=now))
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
    *,
    now: dt.datetime,
) -> RegisteredSession:
    """Enroll a new pseudonymous participant in a study and assign a counterbalanced order.

    The study must exist (`ensure_study`) unless `conditions` is given, which creates it. The
    order is the one least used among participants still taking part (`db.counterbalance`).
    `seed` defaults to `derive_seed(study_id, code)`. The link token is issued by
    `db.tokens.issue_token`: the session stores its keyed hash, the clear token is returned once
    (`RegisteredSession.token`). The first enrollment freezes the study's registered analysis
    plan, if it has one (`analysis_plans.frozen_at`; `study.plan`).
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
    now = _now(now)
    issued = issue_token(engine)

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
            study = Study(id=study_id, title=study_id, conditions=conds, created_at=now)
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
                Session.status.not_in(ENDED_WITHOUT_DATA),
            )
        ).all()
        order_index = assign_order_index(list(active), len(orders))
        last = s.scalar(select(func.max(Session.enrollment_index)).where(Session.study_id == study_id))
        participant = Participant(code=code, created_at=now)
        session = Session(
            participant=participant,
            study_id=study_id,
            enrollment_index=0 if last is None else last + 1,
            order_index=order_index,
            condition_order=orders[order_index],
            token=issued.digest,
            seed=seed,
            simulated=bool(simulated),
            created_at=now,
        )
        s.add_all([participant, session])
        plan = s.get(RegisteredPlan, study_id)
        if plan is not None and plan.frozen_at is None:
            plan.frozen_at = now  # the first enrollment freezes the registered analysis plan
        s.flush()
        return RegisteredSession(
            participant_id=participant.id,
            session_id=session.id,
            code=code,
            study_id=study_id,
            condition_order=list(session.condition_order),
            order_index=order_index,
            token=issued.clear,
            seed=seed,
            enrollment_index=session.enrollment_index,
        )

    return run_write(engine, write)


def _participant(s: OrmSession, code: str) -> Participant:
    participant = s.scalar(select(Participant).where(Participant.code == code))
    if participant is None:
        raise ValueError(f"unknown participant code {code!r}")
    return participant


def withdraw_participant(engine: Engine, code: str, *, now: dt.datetime) -> None:
    """Mark a participant withdrawn (rows kept for the audit trail; excluded from balancing)."""
    v.participant_code(code)
    now = _now(now)

    def write(s: OrmSession) -> None:
        participant = _participant(s, code)
        if not participant.withdrawn:
            participant.withdrawn = True
            participant.withdrawn_at = now
        for session in participant.sessions:
            if session.status != "withdrawn":
                # the status before, so that `db.enrollment.reinstate_participant` can restore it
                previous = {"previous_status": session.status,
                            "previous_ended_at": None if session.ended_at is None else as_utc(session.ended_at).isoformat()}
                session.status = "withdrawn"
                session.ended_at = session.ended_at or now
                s.add(Event(session_id=session.id, kind="withdraw", message=code, payload=previous, created_at=now))

    run_write(engine, write)


def delete_participant(engine: Engine, code: str, *, now: dt.datetime) -> None:
    """Delete a participant and everything recorded for them (sessions cascade)."""
    v.participant_code(code)
    now = _now(now)

    def write(s: OrmSession) -> None:
        participant = _participant(s, code)
        n_sessions = len(participant.sessions)
        s.expunge(participant)
        s.execute(delete(Participant).where(Participant.id == participant.id))
        # no code in the event: after a delete no row may name the participant
        s.add(Event(kind="participant_deleted", payload={"sessions": n_sessions}, created_at=now))

    run_write(engine, write)


# --------------------------------------------------------------------------- sessions


def _session(s: OrmSession, session_id: int) -> Session:
    session = s.get(Session, v.integer(session_id, "session_id"))
    if session is None:
        raise ValueError(f"unknown session id {session_id}")
    return session


def _token_digest(engine: Engine, token: Any) -> Optional[str]:
    """The stored (keyed-hash) form of a presented link token, or None for a token that cannot be
    one (not a string, empty, absurdly long, or holding a NUL byte)."""
    if not isinstance(token, str) or not token.strip() or len(token) > 512 or "\x00" in token:
        return None
    return hash_token(engine, token)


def get_session_by_token(engine: Engine, token: str) -> Optional[Session]:
    """The session behind a participant link's clear token (participant and study loaded), or
    None; the token is hashed first (`db.tokens.hash_token`), the database holds no clear token."""
    digest = _token_digest(engine, token)
    if digest is None:
        return None
    with session_scope(engine, read_only=True) as s:
        return s.scalar(
            select(Session)
            .options(selectinload(Session.participant), selectinload(Session.study))
            .where(Session.token == digest)
        )


def reissue_token(engine: Engine, code: str, study_id: Optional[str] = None, *, now: dt.datetime) -> str:
    """A new participant link for `code` (in `study_id`, required when the code is in several
    studies): stores the new token's keyed hash, which invalidates the old link at once, logs a
    `link_reissued` event (no token in it) and returns the clear token (show it; it is kept nowhere).

    ValueError for an unknown code, a code in several studies without `study_id`, or a deleted
    or withdrawn participant (their session is over)."""
    v.participant_code(code)
    if study_id is not None:
        v.identifier(study_id, "study id")
    now = _now(now)
    issued = issue_token(engine)

    def write(s: OrmSession) -> str:
        participant = _participant(s, code)
        sessions = [x for x in participant.sessions if study_id is None or x.study_id == study_id]
        if not sessions:
            raise ValueError(f"participant {code!r} is not enrolled in study {study_id!r}")
        if len(sessions) > 1:
            raise ValueError(f"participant {code!r} is in several studies "
                             f"({', '.join(x.study_id for x in sessions)}); name one with --study")
        session = sessions[0]
        if participant.withdrawn or session.status == "withdrawn":
            raise ValueError(f"participant {code!r} has withdrawn; no new link is issued")
        session.token = issued.digest
        s.add(Event(session_id=session.id, kind="link_reissued", created_at=now))
        return issued.clear

    return run_write(engine, write)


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


def set_session_status(engine: Engine, session_id: int, status: str, *, now: dt.datetime) -> None:
    """Set a session's status; stamps `started_at` (in_progress) and `ended_at` (completed/withdrawn)."""
    v.one_of(status, SESSION_STATUSES, "session status")
    now = _now(now)

    def write(s: OrmSession) -> None:
        session = _session(s, session_id)
        session.status = status
        if status == "in_progress" and session.started_at is None:
            session.started_at = now
        if status in ("completed",) + ENDED_WITHOUT_DATA and session.ended_at is None:
            session.ended_at = now

    run_write(engine, write)


def record_consent(engine: Engine, session_id: int, *, now: dt.datetime) -> None:
    """The participant consented: the consent event and status "in_progress" (with `started_at`)
    in one transaction, so a crash leaves both or neither. Idempotent: a second call writes nothing,
    and so does a call on a session that declined or was withdrawn."""
    now = _now(now)

    def write(s: OrmSession) -> None:
        session = s.get(Session, v.integer(session_id, "session_id"), with_for_update=True)
        if session is None:
            raise ValueError(f"unknown session id {session_id}")
        if session.status in ENDED_WITHOUT_DATA:  # declined (e.g. in another window) or withdrawn: nothing
            return
        seen = s.scalar(select(Event.id).where(Event.session_id == session.id, Event.kind == CONSENT_EVENT).limit(1))
        if seen is None:
            s.add(Event(session_id=session.id, kind=CONSENT_EVENT, created_at=now))
        if session.status == "registered":
            session.status = "in_progress"
        if session.started_at is None:
            session.started_at = now

    run_write(engine, write)


def set_current_step(engine: Engine, session_id: int, step: str) -> None:
    """Remember where the participant is (an engine-defined step id, at most 200 characters).

    The step is derived from the recorded rows (the engine plans it again on every page), so this
    write is committed without a disk sync (`run_write(synced=False)`): a machine crash may lose
    it, never a row it was derived from. It saves one sync per page change (issue 18)."""
    if not isinstance(step, str) or not step or len(step) > 200:
        raise ValueError(f"step must be a non-empty string of at most 200 characters, got {step!r}")

    def write(s: OrmSession) -> None:
        _session(s, session_id).current_step = step

    run_write(engine, write, synced=False)


# --------------------------------------------------------------------------- blocks, targets


def start_block(
    engine: Engine, session_id: int, method: str, position: int, kind: str, *, now: dt.datetime
) -> int:
    """The block of (session, method, kind), created if new and started at `now`; returns its id
    (idempotent: an existing block keeps its start)."""
    v.one_of(kind, BLOCK_KINDS, "block kind")
    v.integer(position, "position", minimum=0)
    v.identifier(method, "method")
    now = _now(now)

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
        block = Block(session_id=session_id, method=method, position=int(position), kind=kind,
                      started_at=now)
        s.add(block)
        s.flush()
        return block.id

    return run_write(engine, write)


def finish_block(engine: Engine, block_id: int, skipped: bool = False, *, now: dt.datetime) -> None:
    """Stamp a block's end at `now` (kept if already set); `skipped` marks practice skipped by the
    experimenter."""
    v.flag(skipped, "skipped")
    now = _now(now)

    def write(s: OrmSession) -> None:
        block = s.get(Block, v.integer(block_id, "block_id"))
        if block is None:
            raise ValueError(f"unknown block id {block_id}")
        block.ended_at = block.ended_at or now
        block.skipped = bool(skipped) or block.skipped

    run_write(engine, write)


def skip_block(engine: Engine, session_id: int, block_id: int, payload: Optional[dict[str, Any]] = None,
               *, now: dt.datetime) -> None:
    """The experimenter skipped a (practice) block: its end, the skipped mark and the
    "practice_skipped" event in one transaction (a crash leaves both or neither; a second call on a
    block already skipped writes nothing)."""
    if payload is not None:
        _check_json(payload, "payload")
    now = _now(now)

    def write(s: OrmSession) -> None:
        block = s.get(Block, v.integer(block_id, "block_id"), with_for_update=True)
        if block is None or block.session_id != session_id:
            raise ValueError(f"unknown block id {block_id} of session {session_id}")
        if block.skipped:
            return
        block.ended_at = block.ended_at or now
        block.skipped = True
        s.add(Event(session_id=session_id, kind="practice_skipped", payload=payload, created_at=now))

    run_write(engine, write)


def _target_values(t: NewTarget) -> dict[str, Any]:
    """A NewTarget checked and laid out as the target row's columns (ValueError on bad input)."""
    if not isinstance(t, NewTarget):
        raise ValueError(f"targets must be NewTarget values, got {type(t).__name__}")
    v.integer(t.index, "target index", minimum=0)
    if t.task is not None:
        v.identifier(t.task, "task")
    style_1, style_2 = style_columns(t.style)
    tol_1, tol_2 = style_columns(t.tolerance)
    if len(t.style) != len(t.tolerance):
        raise ValueError(f"style {t.style!r} and tolerance {t.tolerance!r} differ in length")
    return dict(
        index=int(t.index),
        task=t.task,
        target_style_1=v.number(style_1, "style[0]", optional=False),
        target_style_2=v.number(style_2, "style[1]"),
        tolerance_1=v.number(tol_1, "tolerance[0]", optional=False, positive=True),
        tolerance_2=v.number(tol_2, "tolerance[1]", positive=True),
        attempt_limit=v.integer(t.limit, "attempt_limit", minimum=1, optional=True),
        preview_allowed=v.flag(t.preview_allowed, "preview_allowed"),
    )


def add_targets(
    engine: Engine, block_id: int, targets: Sequence[NewTarget], *, now: dt.datetime
) -> list[int]:
    """Create a block's targets (one transaction); returns their ids in the order given.

    Idempotent on (block, index): a target that exists is kept as it is. Styles and tolerances are
    in the task's units (driving km/h & ft, robot cm); `limit` counts real attempts.
    """
    rows = [_target_values(t) for t in targets]
    indices = [r["index"] for r in rows]
    if len(set(indices)) != len(indices):
        raise ValueError(f"target indices repeat: {indices}")
    now = _now(now)

    def write(s: OrmSession) -> list[int]:
        if s.get(Block, v.integer(block_id, "block_id")) is None:
            raise ValueError(f"unknown block id {block_id}")
        existing = dict(s.execute(
            select(Target.index, Target.id).where(Target.block_id == block_id, Target.index.in_(indices))
        ).all())
        new = [Target(block_id=block_id, created_at=now, **r) for r in rows if r["index"] not in existing]
        s.add_all(new)
        s.flush()
        existing.update({t.index: t.id for t in new})
        return [existing[i] for i in indices]

    return run_write(engine, write)


def add_target(engine: Engine, block_id: int, target: NewTarget, *, now: dt.datetime) -> int:
    """One target of a block (see `add_targets`); returns its id."""
    return add_targets(engine, block_id, [target], now=now)[0]


def finish_target(engine: Engine, target_id: int, status: str, *, now: dt.datetime) -> None:
    """Close a target as "succeeded" or "exhausted" at `now` (repeating the same status is a no-op).

    The engine does not decide this: `record_attempt` closes a target by the target-ending rule in
    the attempt's own transaction, and `settle_target` heals one whose end was not recorded.
    """
    v.one_of(status, TARGET_END_STATUSES, "target status")
    now = _now(now)

    def write(s: OrmSession) -> None:
        target = _open_target(s, target_id, allow_status=status)
        if target.status != status:
            target.status = status
            target.finished_at = now

    run_write(engine, write)


def settle_target(engine: Engine, target_id: int, *, now: dt.datetime) -> str:
    """Apply the target-ending rule (`db.values.target_end_status`) to an open target's recorded
    attempts, closing it if its end condition is met; returns its status after the write."""
    now = _now(now)

    def write(s: OrmSession) -> str:
        target = s.get(Target, v.integer(target_id, "target_id"), with_for_update=True)
        if target is None:
            raise ValueError(f"unknown target id {target_id}")
        if target.status != "open":
            return target.status
        any_success, real = s.execute(
            select(func.count().filter(AttemptRow.success.is_(True)),
                   func.count().filter(AttemptRow.is_real.is_(True)))
            .where(AttemptRow.target_id == target.id)
        ).one()
        status = target_end_status(None, real, target.attempt_limit, any_success=bool(any_success))
        if status != "open":
            target.status, target.finished_at = status, now
        return status

    return run_write(engine, write)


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


def list_attempts(engine: Engine, target_id: int) -> list[AttemptRow]:
    """A target's attempt rows by number, with their outcomes loaded."""
    with session_scope(engine, read_only=True) as s:
        return list(
            s.scalars(
                select(AttemptRow)
                .options(selectinload(AttemptRow.outcomes))
                .where(AttemptRow.target_id == target_id)
                .order_by(AttemptRow.number)
            )
        )


# --------------------------------------------------------------------------- session state


def _attempt_value(row: AttemptRow) -> Attempt:
    """An attempt row (outcomes loaded) as the `Attempt` value."""
    outcomes = tuple(
        Outcome(task=o.task, style=style_tuple(o.achieved_style_1, o.achieved_style_2),
                error=o.style_error, within=bool(o.within_tolerance), task_error=o.task_error)
        for o in sorted(row.outcomes, key=lambda o: o.id)
    )
    return Attempt(
        id=row.id, target_id=row.target_id, number=row.number, kind=row.kind,
        is_real=bool(row.is_real), task=row.task, latent=(row.latent_1, row.latent_2),
        query=(row.query_a, row.query_b), choice=row.choice, outcomes=outcomes,
        success=row.success, style_error=row.style_error, task_error=row.task_error,
        shown_at=row.shown_at, acted_at=row.acted_at, decision_time_ms=row.decision_time_ms,
        browser_shown_ms=row.browser_shown_ms, browser_acted_ms=row.browser_acted_ms,
        decision_time_source=row.decision_time_source, action_key=row.action_key, details=row.details,
    )


def session_id_for_token(engine: Engine, token: str) -> Optional[int]:
    """The id of the session behind a participant link's clear token, or None (hashed first)."""
    digest = _token_digest(engine, token)
    if digest is None:
        return None
    with session_scope(engine, read_only=True) as s:
        return s.scalar(select(Session.id).where(Session.token == digest))


def _state_queries() -> dict[str, Any]:
    """The statements `load_session_state` runs, built once (bound to the session id `:sid`)."""
    sid = bindparam("sid")
    blocks = select(Block.id).where(Block.session_id == sid)
    targets = select(Target.id).where(Target.block_id.in_(blocks))
    return {
        "session": select(Session.id, Session.study_id, Participant.code, Session.status, Session.condition_order,
                          Session.seed, Session.current_step, Participant.withdrawn)
        .join(Participant, Participant.id == Session.participant_id).where(Session.id == sid),
        "events": select(Event.kind).where(Event.session_id == sid),
        "blocks": select(Block.id, Block.method, Block.position, Block.kind, Block.started_at, Block.ended_at,
                         Block.skipped).where(Block.session_id == sid).order_by(Block.id),
        "targets": select(Target.id, Target.block_id, Target.index, Target.task, Target.target_style_1,
                          Target.target_style_2, Target.tolerance_1, Target.tolerance_2, Target.attempt_limit,
                          Target.preview_allowed, Target.status)
        .where(Target.block_id.in_(blocks)).order_by(Target.block_id, Target.index),
        "attempts": select(AttemptRow.id, AttemptRow.target_id, AttemptRow.number, AttemptRow.kind,
                           AttemptRow.is_real, AttemptRow.task, AttemptRow.latent_1, AttemptRow.latent_2,
                           AttemptRow.query_a, AttemptRow.query_b, AttemptRow.choice, AttemptRow.success,
                           AttemptRow.style_error, AttemptRow.task_error, AttemptRow.shown_at, AttemptRow.acted_at,
                           AttemptRow.decision_time_ms, AttemptRow.browser_shown_ms, AttemptRow.browser_acted_ms,
                           AttemptRow.decision_time_source, AttemptRow.action_key, AttemptRow.details)
        .where(AttemptRow.target_id.in_(targets)).order_by(AttemptRow.target_id, AttemptRow.number),
        "outcomes": select(AttemptOutcome.attempt_id, AttemptOutcome.task, AttemptOutcome.achieved_style_1,
                           AttemptOutcome.achieved_style_2, AttemptOutcome.style_error,
                           AttemptOutcome.within_tolerance, AttemptOutcome.task_error)
        .where(AttemptOutcome.attempt_id.in_(select(AttemptRow.id).where(AttemptRow.target_id.in_(targets))))
        .order_by(AttemptOutcome.id),
        "questionnaires": select(QuestionnaireAnswer.method).where(QuestionnaireAnswer.session_id == sid).distinct(),
        "open_answers": select(OpenAnswer.method, OpenAnswer.question_id).where(OpenAnswer.session_id == sid),
    }


_STATE_QUERIES = _state_queries()


def load_session_state(engine: Engine, session_id: int) -> SessionState:
    """Everything recorded about one session, read in one transaction (LookupError if it is gone).

    Prebuilt column selects, one per table, on the session's connection (no ORM objects): this
    runs on every step of every participant, so it is kept cheap.
    """
    sid = {"sid": v.integer(session_id, "session_id")}
    q = _STATE_QUERIES
    with session_scope(engine, read_only=True) as s:
        c = s.connection()
        row = c.execute(q["session"], sid).one_or_none()
        if row is None:
            raise LookupError(f"session {session_id} no longer exists")
        events = c.execute(q["events"], sid).scalars().all()
        block_rows = c.execute(q["blocks"], sid).all()
        target_rows = c.execute(q["targets"], sid).all()
        attempt_rows = c.execute(q["attempts"], sid).all()
        outcome_rows = c.execute(q["outcomes"], sid).all()
        questionnaires = c.execute(q["questionnaires"], sid).scalars().all()
        opens = c.execute(q["open_answers"], sid).all()
    outcomes: dict[int, list[Outcome]] = {}
    for o in outcome_rows:
        outcomes.setdefault(o.attempt_id, []).append(Outcome(
            task=o.task, style=style_tuple(o.achieved_style_1, o.achieved_style_2), error=o.style_error,
            within=bool(o.within_tolerance), task_error=o.task_error))
    attempts: dict[int, list[Attempt]] = {}
    for a in attempt_rows:
        attempts.setdefault(a.target_id, []).append(Attempt(
            id=a.id, target_id=a.target_id, number=a.number, kind=a.kind, is_real=bool(a.is_real), task=a.task,
            latent=(a.latent_1, a.latent_2), query=(a.query_a, a.query_b), choice=a.choice,
            outcomes=tuple(outcomes.get(a.id, ())), success=a.success, style_error=a.style_error,
            task_error=a.task_error, shown_at=a.shown_at, acted_at=a.acted_at,
            decision_time_ms=a.decision_time_ms, browser_shown_ms=a.browser_shown_ms,
            browser_acted_ms=a.browser_acted_ms, decision_time_source=a.decision_time_source,
            action_key=a.action_key, details=a.details))
    targets: dict[int, list[TargetState]] = {}
    for t in target_rows:
        targets.setdefault(t.block_id, []).append(TargetState(
            id=t.id, block_id=t.block_id, index=t.index, task=t.task,
            style=style_tuple(t.target_style_1, t.target_style_2), tolerance=style_tuple(t.tolerance_1, t.tolerance_2),
            limit=t.attempt_limit, preview_allowed=bool(t.preview_allowed), status=t.status,
            attempts=tuple(attempts.get(t.id, ()))))
    blocks = tuple(
        BlockState(id=b.id, method=b.method, position=b.position, kind=b.kind, started_at=b.started_at,
                   ended_at=b.ended_at, skipped=bool(b.skipped), targets=tuple(targets.get(b.id, ())))
        for b in block_rows
    )
    return SessionState(
        id=row.id, study_id=row.study_id, code=row.code, status=row.status,
        condition_order=tuple(row.condition_order), seed=int(row.seed or 0), current_step=row.current_step,
        withdrawn=bool(row.withdrawn), events=frozenset(events), blocks=blocks,
        questionnaires=frozenset(questionnaires), open_answers=frozenset((m, q) for m, q in opens),
    )


def session_progress(engine: Engine, study_id: Optional[str] = None) -> list[SessionProgress]:
    """Per session (optionally of one study), by enrollment: status, step, real attempts and
    finished targets of the test blocks (practice excluded; what the experimenter console lists)."""
    with session_scope(engine, read_only=True) as s:
        real = dict(s.execute(
            select(Block.session_id, func.count(AttemptRow.id))
            .join(Target, Target.block_id == Block.id).join(AttemptRow, AttemptRow.target_id == Target.id)
            .where(AttemptRow.is_real.is_(True), Block.kind == "test").group_by(Block.session_id)
        ).all())
        done = dict(s.execute(
            select(Block.session_id, func.count(Target.id)).join(Target, Target.block_id == Block.id)
            .where(Target.status != "open", Block.kind == "test").group_by(Block.session_id)
        ).all())
    return [
        SessionProgress(
            session_id=x.id, code=x.participant.code, condition_order=tuple(x.condition_order),
            status=x.status, withdrawn=bool(x.participant.withdrawn), current_step=x.current_step,
            real_attempts=int(real.get(x.id, 0)), targets_done=int(done.get(x.id, 0)),
            simulated=bool(x.simulated),
        )
        for x in list_sessions(engine, study_id)
    ]


# --------------------------------------------------------------------------- attempts


def _outcome(item: Outcome) -> Outcome:
    if not isinstance(item, Outcome):
        raise ValueError(f"outcomes must be db.values.Outcome values, got {type(item).__name__}")
    v.identifier(item.task, "outcome task")
    style = tuple(item.style)
    style_columns(style)  # 1 or 2 values
    return Outcome(
        task=item.task,
        style=tuple(v.number(x, f"outcome style[{i}]", optional=False) for i, x in enumerate(style)),
        error=v.number(item.error, "outcome error", optional=False),
        within=v.flag(item.within, "outcome within"),
        task_error=v.number(item.task_error, "outcome task_error"),
    )


def _latent(value: Any) -> tuple[Optional[float], Optional[float]]:
    values = tuple(value) if isinstance(value, (tuple, list)) else None
    if values is None or len(values) > 2:
        raise ValueError(f"latent must be a tuple of at most two numbers, got {value!r}")
    values = values + (None,) * (2 - len(values))
    return v.number(values[0], "latent[0]"), v.number(values[1], "latent[1]")


def _pair(value: Any, what: str) -> tuple[Any, Any]:
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ValueError(f"{what} must be a pair (first, second), got {value!r}")
    return value[0], value[1]


def _checked_attempt(a: Attempt, now: dt.datetime) -> dict[str, Any]:
    """An Attempt checked and laid out as the attempt row's columns (ValueError on bad input).

    Decision time: given (source "given"), else the browser's `browser_acted_ms` −
    `browser_shown_ms` when both are set (source "browser"), else `now` − `shown_at` in ms, never
    negative (source "server").
    """
    if not isinstance(a, Attempt):
        raise ValueError(f"attempt must be a db.values.Attempt, got {type(a).__name__}")
    v.one_of(a.kind, ATTEMPT_KINDS, "attempt kind")
    v.flag(a.is_real, "is_real")
    if a.task is not None:
        v.identifier(a.task, "task")
    lat_1, lat_2 = _latent(a.latent)
    q_a, q_b = _pair(a.query, "query")
    q_a = v.integer(q_a, "query[0]", minimum=0, optional=True)
    q_b = v.integer(q_b, "query[1]", minimum=0, optional=True)
    choice = v.integer(a.choice, "choice", minimum=0, optional=True)
    if choice is not None and choice > 1:
        raise ValueError(f"choice must be 0 (first preferred) or 1 (second), got {choice}")
    if a.kind == "query" and (q_a is None or q_b is None or choice is None):
        raise ValueError("a query attempt needs both query indices and the choice")
    if a.kind != "query" and lat_1 is None:
        raise ValueError(f"a {a.kind} attempt needs the latent point (latent[0] at least)")
    outs = [_outcome(o) for o in a.outcomes]
    tasks = [o.task for o in outs]
    if len(set(tasks)) != len(tasks):
        raise ValueError(f"outcomes repeat a task: {tasks}")
    if a.shown_at is not None and not isinstance(a.shown_at, dt.datetime):
        raise ValueError(f"shown_at must be a datetime (UTC), got {a.shown_at!r}")
    key = a.action_key
    if key is not None and (not isinstance(key, str) or not 0 < len(key) <= 128):
        raise ValueError("action_key must be a string of 1-128 characters")
    if a.details is not None:
        _check_json(a.details, "details")
    decision = v.number(a.decision_time_ms, "decision_time_ms")
    shown = as_utc(a.shown_at)
    b_shown = v.number(a.browser_shown_ms, "browser_shown_ms")
    b_acted = v.number(a.browser_acted_ms, "browser_acted_ms")
    if b_shown is not None and b_acted is not None and b_acted < b_shown:
        raise ValueError(f"browser_acted_ms ({b_acted}) is before browser_shown_ms ({b_shown})")
    source = "given" if decision is not None else None
    if decision is None and b_shown is not None and b_acted is not None:
        decision, source = b_acted - b_shown, "browser"
    elif decision is None and shown is not None:
        decision, source = max(0.0, (now - shown).total_seconds() * 1000.0), "server"
    return dict(
        kind=a.kind, is_real=bool(a.is_real), task=a.task, latent_1=lat_1, latent_2=lat_2,
        query_a=q_a, query_b=q_b, choice=choice,
        style_error=v.number(a.style_error, "style_error"),
        task_error=v.number(a.task_error, "task_error"),
        success=v.flag(a.success, "success", optional=True),
        shown_at=shown, acted_at=now, decision_time_ms=decision, browser_shown_ms=b_shown,
        browser_acted_ms=b_acted, decision_time_source=source, action_key=key, details=a.details,
        outcomes=[
            dict(task=o.task, achieved_style_1=style_columns(o.style)[0],
                 achieved_style_2=style_columns(o.style)[1], style_error=o.error,
                 task_error=o.task_error, within_tolerance=o.within)
            for o in outs
        ],
    )


# the inserts of `record_attempt`, built once: Core statements (no unit of work for three rows)
_INSERT_ATTEMPT = insert(AttemptRow.__table__).returning(AttemptRow.__table__.c.id)
_INSERT_OUTCOMES = insert(AttemptOutcome.__table__)


def _recorded_value(attempt_id: int, target_id: int, number: int, row: Mapping[str, Any]) -> Attempt:
    """The `Attempt` value of a row just inserted from `row` (the `_checked_attempt` columns)."""
    return Attempt(
        id=attempt_id, target_id=target_id, number=number, kind=row["kind"], is_real=row["is_real"],
        task=row["task"], latent=(row["latent_1"], row["latent_2"]), query=(row["query_a"], row["query_b"]),
        choice=row["choice"],
        outcomes=tuple(Outcome(task=o["task"], style=style_tuple(o["achieved_style_1"], o["achieved_style_2"]),
                               error=o["style_error"], within=bool(o["within_tolerance"]), task_error=o["task_error"])
                       for o in row["outcomes"]),
        success=row["success"], style_error=row["style_error"], task_error=row["task_error"],
        shown_at=row["shown_at"], acted_at=row["acted_at"], decision_time_ms=row["decision_time_ms"],
        browser_shown_ms=row["browser_shown_ms"], browser_acted_ms=row["browser_acted_ms"],
        decision_time_source=row["decision_time_source"], action_key=row["action_key"], details=row["details"],
    )


def _recorded_by_key(s: OrmSession, action_key: str) -> Optional[Recorded]:
    """The duplicate rule: the attempt recorded with `action_key` (with its target's status and
    real-attempt count), or None (one indexed lookup; the full read only for a repeated key)."""
    if s.scalar(select(AttemptRow.id).where(AttemptRow.action_key == action_key)) is None:
        return None
    earlier = s.scalar(
        select(AttemptRow).options(selectinload(AttemptRow.outcomes))
        .where(AttemptRow.action_key == action_key)
    )
    if earlier is None:
        return None
    status, real = s.execute(
        select(Target.status, func.count(AttemptRow.id).filter(AttemptRow.is_real.is_(True)))
        .outerjoin(AttemptRow, AttemptRow.target_id == Target.id)
        .where(Target.id == earlier.target_id).group_by(Target.id)
    ).one()
    return Recorded(attempt=_attempt_value(earlier), duplicate=True, target_status=status,
                    real_attempts=int(real))


def find_attempt(engine: Engine, action_key: str) -> Optional[Recorded]:
    """The attempt already recorded with `action_key` (`duplicate=True`), or None: callers check
    this before acting so that a repeated action key does not act twice."""
    if not isinstance(action_key, str) or not action_key:
        return None
    with session_scope(engine, read_only=True) as s:
        return _recorded_by_key(s, action_key)


def record_attempt(engine: Engine, target_id: int, attempt: Attempt, *, now: dt.datetime) -> Recorded:
    """Record one attempt on an open target at `now`, numbered 1, 2, ... within the target, and
    close the target in the same transaction when the target-ending rule says so.

    `kind` is click | slider | preview (need `latent[0]`) or query (needs both `query` indices
    and `choice` 0/1). Real attempts beyond the target's `attempt_limit` are refused. The
    duplicate rule: with an `action_key` recorded before, the earlier attempt is returned
    unchanged (`duplicate=True`; the key must belong to the same target).
    """
    now = _now(now)
    values = _checked_attempt(attempt, now)
    action_key = values["action_key"]

    def write(s: OrmSession) -> Recorded:
        if action_key is not None:
            earlier = _recorded_by_key(s, action_key)
            if earlier is not None:
                if earlier.attempt.target_id != target_id:
                    raise ValueError(
                        f"action_key {action_key!r} was already used on target {earlier.attempt.target_id}"
                    )
                return earlier
        target = _open_target(s, target_id)
        last, real = s.execute(
            select(func.max(AttemptRow.number), func.count().filter(AttemptRow.is_real.is_(True)))
            .where(AttemptRow.target_id == target.id)
        ).one()
        if values["is_real"] and target.attempt_limit is not None and real >= target.attempt_limit:
            raise ValueError(
                f"target {target_id} has used all {target.attempt_limit} real attempts"
            )
        number = (last or 0) + 1
        columns = {k: v for k, v in values.items() if k != "outcomes"}
        attempt_id = s.execute(_INSERT_ATTEMPT, {"target_id": target.id, "number": number, **columns}).scalar_one()
        if values["outcomes"]:
            s.execute(_INSERT_OUTCOMES, [{"attempt_id": attempt_id, **o} for o in values["outcomes"]])
        real += int(values["is_real"])
        status = target_end_status(values["success"], real, target.attempt_limit)
        if status != "open":
            target.status, target.finished_at = status, now
        return Recorded(attempt=_recorded_value(attempt_id, target.id, number, values), duplicate=False,
                        target_status=status, real_attempts=real)

    return run_write(engine, write)


# --------------------------------------------------------------------------- answers, events


def _check_json(value: Any, what: str) -> None:
    try:
        json.dumps(value, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be JSON-serialisable: {exc}") from None


def _answer_text(text: Any) -> str:
    """A free-text answer as stored: a string without NUL bytes (PostgreSQL cannot store them in
    text; refused here so that SQLite and PostgreSQL behave the same). ValueError otherwise."""
    if not isinstance(text, str):
        raise ValueError(f"answer text must be a string, got {type(text).__name__}")
    if "\x00" in text:
        raise ValueError("answer text must not contain NUL bytes (\\x00)")
    return text


def _checked_likert(method: str, answers: Mapping[str, int], scales: Mapping[str, Optional[str]]) -> dict[str, int]:
    """item id -> value of a Likert submission, every id, value (1-7) and scale id checked first
    (ValueError naming the bad one), so one bad value stores nothing."""
    v.identifier(method, "method")
    if not isinstance(answers, Mapping) or not answers:
        raise ValueError("answers must be a non-empty mapping item_id -> value 1-7")
    clean = {v.identifier(item, "item id"): v.likert(item, value) for item, value in answers.items()}
    for item, scale in scales.items():
        if scale is not None:
            v.identifier(scale, f"scale of {item!r}")
    return clean


def save_questionnaire(
    engine: Engine,
    session_id: int,
    method: str,
    answers: Mapping[str, int],
    scales: Mapping[str, Optional[str]],
    *,
    now: dt.datetime,
) -> int:
    """Store Likert answers (1–7, as given) for one method; re-submitting overwrites. Returns the count.

    Every value is checked before anything is written: one bad value stores nothing.
    """
    clean = _checked_likert(method, answers, scales)
    now = _now(now)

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
        for item, value in clean.items():
            row = existing.get(item)
            if row is None:
                row = QuestionnaireAnswer(session_id=session_id, method=method, item_id=item)
                s.add(row)
            row.value, row.scale, row.answered_at = value, scales.get(item), now
        return len(clean)

    return run_write(engine, write)


def submit_questionnaire(
    engine: Engine,
    session_id: int,
    method: str,
    answers: Mapping[str, int],
    scales: Mapping[str, Optional[str]],
    open_answers: Optional[Mapping[str, str]] = None,
    *,
    now: dt.datetime,
) -> tuple[bool, dict[str, int], dict[str, str]]:
    """One complete questionnaire submission for `method`: every Likert answer and every open
    answer in one transaction; **the first complete submission wins**.

    Returns (written, stored Likert answers, stored open answers of `method`): `written` is False
    when a submission for (session, method) was recorded before, and then nothing is written (the
    caller compares the stored answers with its own). Everything is checked before any write.
    """
    clean = _checked_likert(method, answers, scales)
    opens: dict[str, str] = {}
    for qid, text in (open_answers or {}).items():
        v.identifier(qid, "question id")
        _answer_text(text)
        opens[qid] = text
    now = _now(now)

    def write(s: OrmSession) -> tuple[bool, dict[str, int], dict[str, str]]:
        # the session row lock serialises two views' submissions (PostgreSQL; SQLite locks the file)
        session = s.get(Session, v.integer(session_id, "session_id"), with_for_update=True)
        if session is None:
            raise ValueError(f"unknown session id {session_id}")
        stored = dict(s.execute(
            select(QuestionnaireAnswer.item_id, QuestionnaireAnswer.value)
            .where(QuestionnaireAnswer.session_id == session_id, QuestionnaireAnswer.method == method)
        ).all())
        if stored:
            stored_open = dict(s.execute(
                select(OpenAnswer.question_id, OpenAnswer.text)
                .where(OpenAnswer.session_id == session_id, OpenAnswer.method == method)
            ).all())
            return False, stored, stored_open
        s.add_all(QuestionnaireAnswer(session_id=session_id, method=method, item_id=item, value=value,
                                      scale=scales.get(item), answered_at=now) for item, value in clean.items())
        s.add_all(OpenAnswer(session_id=session_id, method=method, question_id=qid, text=text, answered_at=now)
                  for qid, text in opens.items())
        return True, clean, opens

    return run_write(engine, write)


def complete_session(engine: Engine, session_id: int, final_answers: Mapping[str, str], *, now: dt.datetime) -> bool:
    """The final page: its open answers (method "final") and status "completed" (with `ended_at`)
    in one transaction, so a crash leaves both or neither. The first submission wins: a session
    already completed writes nothing and returns False."""
    opens: dict[str, str] = {}
    for qid, text in final_answers.items():
        v.identifier(qid, "question id")
        _answer_text(text)
        opens[qid] = text
    now = _now(now)

    def write(s: OrmSession) -> bool:
        session = s.get(Session, v.integer(session_id, "session_id"), with_for_update=True)
        if session is None:
            raise ValueError(f"unknown session id {session_id}")
        if session.status in ("completed",) + ENDED_WITHOUT_DATA:
            return False
        have = set(s.scalars(select(OpenAnswer.question_id).where(
            OpenAnswer.session_id == session_id, OpenAnswer.method == "final")).all())
        s.add_all(OpenAnswer(session_id=session_id, method="final", question_id=qid, text=text, answered_at=now)
                  for qid, text in opens.items() if qid not in have)
        session.status = "completed"
        session.ended_at = session.ended_at or now
        return True

    return run_write(engine, write)


def questionnaire_answers(engine: Engine, session_id: int, method: str) -> tuple[dict[str, int], dict[str, str]]:
    """The stored (Likert answers, open answers) of one method's questionnaire."""
    with session_scope(engine, read_only=True) as s:
        likert = dict(s.execute(
            select(QuestionnaireAnswer.item_id, QuestionnaireAnswer.value)
            .where(QuestionnaireAnswer.session_id == session_id, QuestionnaireAnswer.method == method)
        ).all())
        opens = dict(s.execute(
            select(OpenAnswer.question_id, OpenAnswer.text)
            .where(OpenAnswer.session_id == session_id, OpenAnswer.method == method)
        ).all())
    return likert, opens


def save_open_answer(
    engine: Engine, session_id: int, method: str, question_id: str, text: str, *, now: dt.datetime
) -> None:
    """Store an open-ended answer (free text, or a choice such as the preferred method)."""
    v.identifier(method, "method")
    v.identifier(question_id, "question id")
    _answer_text(text)
    now = _now(now)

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
        row.text, row.answered_at = text, now

    run_write(engine, write)


def log_event(
    engine: Engine,
    kind: str,
    message: Optional[str] = None,
    session_id: Optional[int] = None,
    payload: Optional[dict[str, Any]] = None,
    *,
    now: dt.datetime,
) -> int:
    """Append to the event log at `now` (page shown, error, experimenter action); returns its id."""
    v.identifier(kind, "event kind")
    if message is not None and not isinstance(message, str):
        raise ValueError(f"event message must be a string, got {type(message).__name__}")
    if payload is not None:
        _check_json(payload, "payload")
    now = _now(now)

    def write(s: OrmSession) -> int:
        if session_id is not None:
            _session(s, session_id)
        event = Event(kind=kind, message=message, session_id=session_id, payload=payload, created_at=now)
        s.add(event)
        s.flush()
        return event.id

    return run_write(engine, write)


def recent_event_payloads(engine: Engine, kind: str, limit: int = 50) -> list[dict[str, Any]]:
    """The payloads of the newest `limit` events of `kind` (any session or none), newest first."""
    v.identifier(kind, "event kind")
    with session_scope(engine, read_only=True) as s:
        rows = s.scalars(select(Event.payload).where(Event.kind == kind).order_by(Event.id.desc()).limit(int(limit)))
        return [dict(p or {}) for p in rows]


def session_event_payloads(engine: Engine, session_id: int, kind: str) -> list[dict[str, Any]]:
    """The payloads of a session's events of `kind`, oldest first (an event without one gives {}):
    what the app reads back to restore a page (e.g. a result already acknowledged, a
    questionnaire's answers given so far)."""
    v.identifier(kind, "event kind")
    sid = v.integer(session_id, "session_id")
    with session_scope(engine, read_only=True) as s:
        rows = s.scalars(select(Event.payload).where(Event.session_id == sid, Event.kind == kind).order_by(Event.id))
        return [dict(p or {}) for p in rows]
