"""Enrollment: studies, participants and their sessions' coming and going.

`ensure_study` creates a study; `register_participant` enrolls a pseudonymous participant with a
counterbalanced order (`db.counterbalance`) and a link token (`db.tokens`: the database keeps its
keyed hash, the clear token is returned once); `reissue_token` replaces a lost link; a participant
declines consent (`record_decline`), withdraws (`withdraw_participant`, rows kept), comes back
(`reinstate_participant`) or is deleted with everything recorded (`delete_participant`). The
anonymous study link that registers participants on arrival is `db.study_links`.

Every write is one short transaction (`db.session.run_write`, retried on transient contention;
each write re-reads what it decides on, so a retry is safe); bad input raises ValueError (the
types of `db.errors`) with a one-line message before anything is written. Only plain values leave
this module.
"""

from __future__ import annotations

import datetime as dt
import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Optional

from sqlalchemy import Engine, delete, func, select
from sqlalchemy.orm import Session as OrmSession

from db import validation as v
from db.counterbalance import assign_order_index, condition_orders
from db.errors import NotEnrolled, ParticipantExists, UnknownStudy
from db.lookups import participant_row, session_row
from db.models import Event, Participant, RegisteredPlan, Session, Study, as_utc
from db.session import run_write, session_scope
from db.tokens import issue_token
from db.values import CONSENT_EVENT, ENDED_WITHOUT_DATA

DECLINE_EVENT = "consent_declined"
REINSTATE_EVENT = "reinstate"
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
    now = v.moment(now)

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
    now = v.moment(now)
    issued = issue_token(engine)

    def write(s: OrmSession) -> RegisteredSession:
        # the study row lock serialises concurrent enrollments (PostgreSQL; SQLite locks the file)
        study = s.get(Study, study_id, with_for_update=True)
        if study is None:
            if conds is None:
                known = s.scalars(select(Study.id).order_by(Study.id)).all()
                raise UnknownStudy(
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
            raise ParticipantExists(f"participant code {code!r} already exists")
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


def participant_exists(engine: Engine, code: str) -> bool:
    """Whether a participant with `code` is in the database (not deleted)."""
    v.participant_code(code)
    with session_scope(engine, read_only=True) as s:
        return s.scalar(select(Participant.id).where(Participant.code == code)) is not None


def withdraw_participant(engine: Engine, code: str, *, now: dt.datetime) -> None:
    """Mark a participant withdrawn (rows kept for the audit trail; excluded from balancing)."""
    v.participant_code(code)
    now = v.moment(now)

    def write(s: OrmSession) -> None:
        participant = participant_row(s, code)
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
    now = v.moment(now)

    def write(s: OrmSession) -> None:
        participant = participant_row(s, code)
        n_sessions = len(participant.sessions)
        s.expunge(participant)
        s.execute(delete(Participant).where(Participant.id == participant.id))
        # no code in the event: after a delete no row may name the participant
        s.add(Event(kind="participant_deleted", payload={"sessions": n_sessions}, created_at=now))

    run_write(engine, write)


def reissue_token(engine: Engine, code: str, study_id: Optional[str] = None, *, now: dt.datetime) -> str:
    """A new participant link for `code` (in `study_id`, required when the code is in several
    studies): stores the new token's keyed hash, which invalidates the old link at once, logs a
    `link_reissued` event (no token in it) and returns the clear token (show it; it is kept nowhere).

    ValueError for an unknown code, a code in several studies without `study_id`, or a deleted
    or withdrawn participant (their session is over)."""
    v.participant_code(code)
    if study_id is not None:
        v.identifier(study_id, "study id")
    now = v.moment(now)
    issued = issue_token(engine)

    def write(s: OrmSession) -> str:
        participant = participant_row(s, code)
        sessions = [x for x in participant.sessions if study_id is None or x.study_id == study_id]
        if not sessions:
            raise NotEnrolled(f"participant {code!r} is not enrolled in study {study_id!r}")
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


# --------------------------------------------------------------------------- consent


def record_decline(engine: Engine, session_id: int, *, now: dt.datetime) -> bool:
    """The participant did not consent: the `consent_declined` event and status `declined` (with
    `ended_at`) in one transaction. Nothing else is ever recorded for the session.

    Returns False (and writes nothing) if the session had already consented, declined, or was
    withdrawn or completed: a decline in a second window cannot undo a consent given in another.
    """
    now = v.moment(now)

    def write(s: OrmSession) -> bool:
        session = session_row(s, session_id, lock=True)
        consented = s.scalar(select(Event.id).where(Event.session_id == session.id,
                                                    Event.kind == CONSENT_EVENT).limit(1))
        if session.status != "registered" or consented is not None:
            return False
        session.status = "declined"
        session.ended_at = now
        s.add(Event(session_id=session.id, kind=DECLINE_EVENT, created_at=now))
        return True

    return run_write(engine, write)


# --------------------------------------------------------------------------- withdraw / reinstate


def reinstate_participant(engine: Engine, code: str, *, now: dt.datetime) -> int:
    """Undo `withdraw_participant`: the participant counts again and each withdrawn
    session gets back the status it had (from the withdraw event; without one: in_progress if
    the participant had consented, else registered). Returns the sessions reinstated.

    ValueError if the code is unknown or the participant is not withdrawn.
    """
    v.participant_code(code)
    now = v.moment(now)

    def write(s: OrmSession) -> int:
        participant = participant_row(s, code)
        withdrawn = [x for x in participant.sessions if x.status == "withdrawn"]
        if not participant.withdrawn and not withdrawn:
            raise ValueError(f"participant {code!r} is not withdrawn")
        participant.withdrawn, participant.withdrawn_at = False, None
        for session in withdrawn:
            last = s.scalar(select(Event).where(Event.session_id == session.id, Event.kind == "withdraw")
                            .order_by(Event.id.desc()).limit(1))
            payload = (last.payload or {}) if last is not None else {}
            previous = payload.get("previous_status")
            if previous not in ("registered", "in_progress", "completed"):
                consented = s.scalar(select(Event.id).where(Event.session_id == session.id,
                                                            Event.kind == CONSENT_EVENT).limit(1))
                previous = "in_progress" if consented is not None else "registered"
            ended = payload.get("previous_ended_at")
            session.status = previous
            session.ended_at = dt.datetime.fromisoformat(ended) if ended else None
            s.add(Event(session_id=session.id, kind=REINSTATE_EVENT, message=code,
                        payload={"status": previous}, created_at=now))
        return len(withdrawn)

    return run_write(engine, write)
