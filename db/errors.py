"""The errors `db` raises, in one place, so that callers tell them apart by type, not by message.

Every refusal is a `ValueError` subclass (bad input, a row that does not exist, a rule of the
study such as the attempt limit): an `except ValueError` written before these types existed still
catches them. `SessionGone` is a `LookupError` (the session was deleted while in use).

`DatabaseError` is the failure of the database itself (unreachable, locked past the retries, disk
full, a value it refused): SQLAlchemy's base error, named here so that the app, the engine and
the CLI catch it without importing SQLAlchemy (`db.session.failure_kind` says which failure).
"""

from __future__ import annotations

from typing import Optional

from sqlalchemy.exc import SQLAlchemyError

DatabaseError = SQLAlchemyError


# --------------------------------------------------------------------------- rows that do not exist


class UnknownStudy(ValueError):
    """No study has that id."""


class ParticipantExists(ValueError):
    """A participant with that code is already enrolled (codes are unique across studies)."""


class UnknownParticipant(ValueError):
    """No participant has that code (never enrolled, or deleted)."""


class NotEnrolled(ValueError):
    """The participant exists but has no session in that study."""


class UnknownSession(ValueError):
    """No session has that id."""


class UnknownBlock(ValueError):
    """No block has that id (or it belongs to another session)."""


class UnknownTarget(ValueError):
    """No target has that id."""


class SessionGone(LookupError):
    """The session was deleted (by the experimenter) while a participant was in it."""


# --------------------------------------------------------------------------- the study's rules


class AttemptLimitReached(ValueError):
    """A real attempt beyond the target's `attempt_limit` (previews are not counted)."""

    def __init__(self, target_id: int, limit: int):
        super().__init__(f"target {target_id} has used all {limit} real attempts")
        self.target_id, self.limit = target_id, limit


class TargetFinished(ValueError):
    """An attempt on (or a different end of) a target that has already ended."""

    def __init__(self, target_id: int, status: str):
        super().__init__(f"target {target_id} is already finished ({status})")
        self.target_id, self.status = target_id, status


class ActionKeyReused(ValueError):
    """An action key recorded on one target was sent again for another target."""

    def __init__(self, action_key: str, target_id: Optional[int]):
        super().__init__(f"action_key {action_key!r} was already used on target {target_id}")
        self.action_key, self.target_id = action_key, target_id


class StudyClosed(ValueError):
    """The study's anonymous link exists but is closed."""


class BadStudyLink(ValueError):
    """No open or closed link of that study has that key (unknown study, wrong or renewed key)."""


class PlanFrozen(ValueError):
    """The plan was frozen by the first enrollment; a change needs an amendment."""


# --------------------------------------------------------------------------- the database file, the key


class SchemaError(ValueError):
    """The database is not (or no longer) what the migrations made: another program's file,
    missing tables or columns, or SQLite's `quick_check` reports damage."""


class NewerSchemaError(ValueError):
    """The database was made by a newer version of this software (an unknown Alembic revision)."""


class TokenKeyError(ValueError):
    """No usable token key for this database (PostgreSQL without a configured key, a bad key)."""


class TokenKeyMismatch(TokenKeyError):
    """This process's token key is not the one the database's links were issued under."""
