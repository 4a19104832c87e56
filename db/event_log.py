"""The event log: pages shown, errors, experimenter actions (`log_event`), and the payloads the
app reads back to restore a page (`session_event_payloads`, `recent_event_payloads`)."""

from __future__ import annotations

import datetime as dt
from typing import Any, Optional

from sqlalchemy import Engine, select
from sqlalchemy.orm import Session as OrmSession

from db import validation as v
from db.lookups import session_row
from db.models import Event
from db.session import run_write, session_scope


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
        v.json_value(payload, "payload")
    now = v.moment(now)

    def write(s: OrmSession) -> int:
        if session_id is not None:
            session_row(s, session_id)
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
