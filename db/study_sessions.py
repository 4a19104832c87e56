"""A participant's session as the app and the engine read and move it: found by its link token,
listed, its status and step set, consent recorded, and everything recorded about it read back in
one transaction (`load_session_state`, the engine's one read per step).

(`db.session` is the other kind of session: the engine and transactions of the database.)
Writes are one short transaction each (`db.session.run_write`); only plain values of `db.values`
leave this module (`SessionInfo`, `SessionState`, `SessionProgress`).
"""

from __future__ import annotations

import datetime as dt
from typing import Any, Optional

from sqlalchemy import Engine, bindparam, func, select
from sqlalchemy.orm import Session as OrmSession

from db import validation as v
from db.errors import NotEnrolled, SessionGone
from db.lookups import participant_row, session_row
from db.models import Attempt as AttemptRow
from db.models import (
    AttemptOutcome,
    Block,
    Event,
    OpenAnswer,
    Participant,
    QuestionnaireAnswer,
    Session,
    Target,
)
from db.session import run_write, session_scope
from db.tokens import hash_token
from db.values import (
    CONSENT_EVENT,
    ENDED_WITHOUT_DATA,
    SESSION_STATUSES,
    Attempt,
    BlockState,
    Outcome,
    SessionInfo,
    SessionProgress,
    SessionState,
    TargetState,
    style_tuple,
)


def _token_digest(engine: Engine, token: Any) -> Optional[str]:
    """The stored (keyed-hash) form of a presented link token, or None for a token that cannot be
    one (not a string, empty, absurdly long, or holding a NUL byte)."""
    if not isinstance(token, str) or not token.strip() or len(token) > 512 or "\x00" in token:
        return None
    return hash_token(engine, token)


_INFO_COLUMNS = (Session.id, Session.study_id, Participant.code, Participant.withdrawn, Participant.withdrawn_at,
                 Session.enrollment_index, Session.order_index, Session.condition_order, Session.status,
                 Session.seed, Session.simulated, Session.current_step, Session.created_at, Session.started_at,
                 Session.ended_at)
_INFO = select(*_INFO_COLUMNS).join(Participant, Participant.id == Session.participant_id)


def _info(row: Any) -> SessionInfo:
    """A row of `_INFO` as the plain `SessionInfo`."""
    return SessionInfo(
        id=row.id, study_id=row.study_id, code=row.code, withdrawn=bool(row.withdrawn),
        withdrawn_at=row.withdrawn_at, enrollment_index=int(row.enrollment_index), order_index=int(row.order_index),
        condition_order=tuple(row.condition_order), status=row.status, seed=int(row.seed or 0),
        simulated=bool(row.simulated), current_step=row.current_step, created_at=row.created_at,
        started_at=row.started_at, ended_at=row.ended_at,
    )


def get_session_by_token(engine: Engine, token: str) -> Optional[SessionInfo]:
    """The session behind a participant link's clear token, or None; the token is hashed first
    (`db.tokens.hash_token`), the database holds no clear token."""
    digest = _token_digest(engine, token)
    if digest is None:
        return None
    with session_scope(engine, read_only=True) as s:
        row = s.execute(_INFO.where(Session.token == digest)).one_or_none()
    return None if row is None else _info(row)


def session_id_for_token(engine: Engine, token: str) -> Optional[int]:
    """The id of the session behind a participant link's clear token, or None (hashed first)."""
    digest = _token_digest(engine, token)
    if digest is None:
        return None
    with session_scope(engine, read_only=True) as s:
        return s.scalar(select(Session.id).where(Session.token == digest))


def find_session(engine: Engine, code: str, study_id: str) -> SessionInfo:
    """The session of participant `code` in `study_id`.

    UnknownParticipant or NotEnrolled (ValueErrors) if the code or its enrollment is unknown.
    """
    with session_scope(engine, read_only=True) as s:
        participant = participant_row(s, v.participant_code(code))
        row = s.execute(_INFO.where(Session.participant_id == participant.id,
                                    Session.study_id == study_id)).one_or_none()
    if row is None:
        raise NotEnrolled(f"participant {code!r} is not enrolled in study {study_id!r}")
    return _info(row)


def list_sessions(engine: Engine, study_id: Optional[str] = None) -> list[SessionInfo]:
    """Every session (optionally of one study), by study and enrollment."""
    query = _INFO if study_id is None else _INFO.where(Session.study_id == study_id)
    with session_scope(engine, read_only=True) as s:
        rows = s.execute(query.order_by(Session.study_id, Session.enrollment_index)).all()
    return [_info(row) for row in rows]


def set_session_status(engine: Engine, session_id: int, status: str, *, now: dt.datetime) -> None:
    """Set a session's status; stamps `started_at` (in_progress) and `ended_at` (completed/withdrawn)."""
    v.one_of(status, SESSION_STATUSES, "session status")
    now = v.moment(now)

    def write(s: OrmSession) -> None:
        session = session_row(s, session_id)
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
    now = v.moment(now)

    def write(s: OrmSession) -> None:
        session = session_row(s, session_id, lock=True)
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
        session_row(s, session_id).current_step = step

    run_write(engine, write, synced=False)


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
                          Target.preview_allowed, Target.status, Target.finished_at)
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
    """Everything recorded about one session, read in one transaction (`SessionGone`, a
    LookupError, if it was deleted).

    Prebuilt column selects, one per table, on the session's connection (no ORM objects): this
    runs on every step of every participant, so it is kept cheap.
    """
    sid = {"sid": v.integer(session_id, "session_id")}
    q = _STATE_QUERIES
    with session_scope(engine, read_only=True) as s:
        c = s.connection()
        row = c.execute(q["session"], sid).one_or_none()
        if row is None:
            raise SessionGone(f"session {session_id} no longer exists")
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
            attempts=tuple(attempts.get(t.id, ())), finished_at=t.finished_at))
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
            session_id=x.id, code=x.code, condition_order=tuple(x.condition_order),
            status=x.status, withdrawn=x.withdrawn, current_step=x.current_step,
            real_attempts=int(real.get(x.id, 0)), targets_done=int(done.get(x.id, 0)),
            simulated=x.simulated,
        )
        for x in list_sessions(engine, study_id)
    ]
