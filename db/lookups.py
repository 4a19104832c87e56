"""Row lookups inside a write or read transaction, shared by `db`'s job modules (ORM rows: they
never leave `db`). Each raises the typed error of `db.errors` when the row does not exist."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session as OrmSession

from db import validation as v
from db.errors import UnknownParticipant, UnknownSession
from db.models import Participant, Session


def session_row(s: OrmSession, session_id: Any, *, lock: bool = False) -> Session:
    """The session row with id `session_id` (locked for update with `lock`); UnknownSession if none."""
    session = s.get(Session, v.integer(session_id, "session_id"), with_for_update=lock)
    if session is None:
        raise UnknownSession(f"unknown session id {session_id}")
    return session


def participant_row(s: OrmSession, code: str) -> Participant:
    """The participant row with `code`; UnknownParticipant if none."""
    participant = s.scalar(select(Participant).where(Participant.code == code))
    if participant is None:
        raise UnknownParticipant(f"unknown participant code {code!r}")
    return participant
