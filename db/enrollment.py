"""Enrollment beyond `db.repository.register_participant`: declining consent, reinstating a
withdrawn participant, and the anonymous study link that registers participants on arrival.

Every write is one short transaction (`db.session.run_write`); bad input raises ValueError with
a one-line message before anything is written.

Anonymous link: `?study=<id>&join=<key>`. `open_study_link` makes (or reopens) it,
`close_study_link` closes it, `new_study_link` replaces the key (the old link stops working).
`join_study` checks the key and that the link is open, then registers a new participant through
`db.repository.register_participant` (the counterbalanced order of `db.counterbalance`; the token
is the one that function issues and returns: nothing here reads a token back from the database).
"""

from __future__ import annotations

import datetime as dt
import secrets
from dataclasses import dataclass
from typing import Optional

from sqlalchemy import Engine, select
from sqlalchemy.orm import Session as OrmSession

from db import repository as repo
from db import validation as v
from db.models import Event, Participant, Session, Study, StudyLink, as_utc
from db.session import run_write, session_scope
from db.values import CONSENT_EVENT

DECLINE_EVENT = "consent_declined"
REINSTATE_EVENT = "reinstate"
JOIN_EVENT = "anonymous_join"
ANONYMOUS_PREFIX = "W"  # codes of participants registered through a study link: W + 10 hex digits


class StudyClosed(ValueError):
    """The study's anonymous link exists but is closed."""


class BadStudyLink(ValueError):
    """No open or closed link of that study has that key (unknown study, wrong or renewed key)."""


@dataclass(frozen=True)
class LinkState:
    """A study's anonymous link: its key, whether it registers anyone now, how many joined."""

    study_id: str
    join_key: str
    open: bool
    joined: int
    changed_at: dt.datetime


def _utc(now: object) -> dt.datetime:
    """The `now` a write is stamped with: an aware datetime (naive is taken as UTC)."""
    if not isinstance(now, dt.datetime):
        raise ValueError(f"now must be a datetime (UTC), got {now!r}")
    return as_utc(now)


# --------------------------------------------------------------------------- consent


def record_decline(engine: Engine, session_id: int, *, now: dt.datetime) -> bool:
    """The participant did not consent: the `consent_declined` event and status `declined` (with
    `ended_at`) in one transaction. Nothing else is ever recorded for the session.

    Returns False (and writes nothing) if the session had already consented, declined, or was
    withdrawn or completed: a decline in a second window cannot undo a consent given in another.
    """
    now = _utc(now)

    def write(s: OrmSession) -> bool:
        session = s.get(Session, v.integer(session_id, "session_id"), with_for_update=True)
        if session is None:
            raise ValueError(f"unknown session id {session_id}")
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
    """Undo `db.repository.withdraw_participant`: the participant counts again and each withdrawn
    session gets back the status it had (from the withdraw event; without one: in_progress if
    the participant had consented, else registered). Returns the sessions reinstated.

    ValueError if the code is unknown or the participant is not withdrawn.
    """
    v.participant_code(code)
    now = _utc(now)

    def write(s: OrmSession) -> int:
        participant = s.scalar(select(Participant).where(Participant.code == code))
        if participant is None:
            raise ValueError(f"unknown participant code {code!r}")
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


# --------------------------------------------------------------------------- anonymous study link


def _link_state(link: StudyLink) -> LinkState:
    return LinkState(link.study_id, link.join_key, bool(link.open), int(link.joined or 0), link.changed_at)


def get_study_link(engine: Engine, study_id: str) -> Optional[LinkState]:
    """The study's anonymous link, or None if it never had one."""
    v.identifier(study_id, "study id")
    with session_scope(engine, read_only=True) as s:
        link = s.get(StudyLink, study_id)
        return None if link is None else _link_state(link)


def _set_link(engine: Engine, study_id: str, *, open_: bool, renew: bool, now: dt.datetime) -> LinkState:
    v.identifier(study_id, "study id")
    now = _utc(now)

    def write(s: OrmSession) -> LinkState:
        if s.get(Study, study_id) is None:
            raise ValueError(f"unknown study {study_id!r} (open it in the console first)")
        link = s.get(StudyLink, study_id, with_for_update=True)
        if link is None:
            link = StudyLink(study_id=study_id, join_key=secrets.token_urlsafe(16), open=open_,
                             created_at=now, changed_at=now, joined=0)
            s.add(link)
        else:
            if renew:
                link.join_key = secrets.token_urlsafe(16)
            link.open, link.changed_at = open_, now
        s.add(Event(kind="study_link", message=study_id,
                    payload={"open": open_, "renewed": bool(renew)}, created_at=now))
        s.flush()
        return _link_state(link)

    return run_write(engine, write)


def open_study_link(engine: Engine, study_id: str, *, now: dt.datetime) -> LinkState:
    """Make the study's anonymous link (a new random key) or reopen the existing one."""
    return _set_link(engine, study_id, open_=True, renew=False, now=now)


def close_study_link(engine: Engine, study_id: str, *, now: dt.datetime) -> LinkState:
    """Close the study's anonymous link: visitors get "this study is closed" (key kept)."""
    if get_study_link(engine, study_id) is None:
        raise ValueError(f"study {study_id!r} has no anonymous link")
    return _set_link(engine, study_id, open_=False, renew=False, now=now)


def new_study_link(engine: Engine, study_id: str, *, now: dt.datetime) -> LinkState:
    """A new key for the study's link (open); the old link stops working (an invalid link)."""
    return _set_link(engine, study_id, open_=True, renew=True, now=now)


def check_study_link(engine: Engine, study_id: object, join_key: object) -> None:
    """Raise BadStudyLink (unknown study or key) or StudyClosed; return None if it may register."""
    if not isinstance(study_id, str) or not isinstance(join_key, str) or not join_key or len(join_key) > 64:
        raise BadStudyLink("this study link is not valid")
    with session_scope(engine, read_only=True) as s:
        link = s.get(StudyLink, study_id) if len(study_id) <= 64 else None
        if link is None or not secrets.compare_digest(link.join_key.encode(), join_key.encode()):
            raise BadStudyLink("this study link is not valid")
        if not link.open:
            raise StudyClosed(f"study {study_id!r} is closed")


def join_study(engine: Engine, study_id: str, join_key: str, *, now: dt.datetime,
               code: Optional[str] = None) -> repo.RegisteredSession:
    """Register a new anonymous participant through the study's link (BadStudyLink, StudyClosed).

    The code is `W` + 10 random hex digits unless given; the order is counterbalanced by
    `register_participant`, which also issues the token returned (the only copy in clear).
    """
    check_study_link(engine, study_id, join_key)
    for _ in range(5):  # a random code that clashes (1 in 10^12) is drawn again
        pick = code or f"{ANONYMOUS_PREFIX}{secrets.token_hex(5).upper()}"
        try:
            reg = repo.register_participant(engine, pick, study_id, now=now)
            break
        except ValueError as exc:
            if code is not None or "already exists" not in str(exc):
                raise
    else:  # pragma: no cover - five clashes in a row
        raise ValueError("could not draw a free participant code")
    now = _utc(now)

    def count(s: OrmSession) -> None:
        link = s.get(StudyLink, study_id, with_for_update=True)
        if link is not None:
            link.joined = int(link.joined or 0) + 1
        s.add(Event(session_id=reg.session_id, kind=JOIN_EVENT, message=study_id, created_at=now))

    run_write(engine, count)
    return reg
