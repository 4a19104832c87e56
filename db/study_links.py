"""The anonymous study link: `?study=<id>&join=<key>` registers participants on arrival.

`open_study_link` makes (or reopens) it, `close_study_link` closes it, `new_study_link` replaces
the key (the old link stops working). `join_study` checks the key and that the link is open, then
registers a new participant through `db.enrollment.register_participant` (the counterbalanced
order of `db.counterbalance`; the token is the one that function issues and returns: nothing here
reads a token back from the database). Each write is one short transaction; refusals raise the
ValueError types of `db.errors` (`BadStudyLink`, `StudyClosed`).
"""

from __future__ import annotations

import datetime as dt
import secrets
from dataclasses import dataclass
from typing import Optional

from sqlalchemy import Engine
from sqlalchemy.orm import Session as OrmSession

from db import validation as v
from db.enrollment import RegisteredSession, register_participant
from db.errors import BadStudyLink, ParticipantExists, StudyClosed, UnknownStudy
from db.models import Event, Study, StudyLink
from db.session import run_write, session_scope

JOIN_EVENT = "anonymous_join"
ANONYMOUS_PREFIX = "W"  # codes of participants registered through a study link: W + 10 hex digits


@dataclass(frozen=True)
class LinkState:
    """A study's anonymous link: its key, whether it registers anyone now, how many joined."""

    study_id: str
    join_key: str
    open: bool
    joined: int
    changed_at: dt.datetime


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
    now = v.moment(now)

    def write(s: OrmSession) -> LinkState:
        if s.get(Study, study_id) is None:
            raise UnknownStudy(f"unknown study {study_id!r} (open it in the console first)")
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
               code: Optional[str] = None) -> RegisteredSession:
    """Register a new anonymous participant through the study's link (BadStudyLink, StudyClosed).

    The code is `W` + 10 random hex digits unless given; the order is counterbalanced by
    `register_participant`, which also issues the token returned (the only copy in clear).
    """
    check_study_link(engine, study_id, join_key)
    for _ in range(5):  # a random code that clashes (1 in 10^12) is drawn again
        pick = code or f"{ANONYMOUS_PREFIX}{secrets.token_hex(5).upper()}"
        try:
            reg = register_participant(engine, pick, study_id, now=now)
            break
        except ParticipantExists:
            if code is not None:
                raise
    else:  # pragma: no cover - five clashes in a row
        raise ValueError("could not draw a free participant code")
    now = v.moment(now)

    def count(s: OrmSession) -> None:
        link = s.get(StudyLink, study_id, with_for_update=True)
        if link is not None:
            link.joined = int(link.joined or 0) + 1
        s.add(Event(session_id=reg.session_id, kind=JOIN_EVENT, message=study_id, created_at=now))

    run_write(engine, count)
    return reg
