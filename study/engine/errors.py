"""The engine's one error type, and how any failure of a participant action becomes one.

Everything a participant action can raise leaves the engine as an `EngineError`: `str(error)` is
the message for the participant (shown as is, on the page), `error.detail` is what goes to the
events log (the original exception), `error.kind` a short machine-readable reason and
`error.retry` whether repeating the action later can succeed (nothing of it was saved, nothing
before it was lost: every write is one committed transaction).

`from_exception(exc)` maps the failures a participant can meet:

- disk full (OSError ENOSPC, SQLite "database or disk is full", PostgreSQL SQLSTATE 53100):
  kind "disk_full", "please call the experimenter", retry;
- database unavailable (any other `OperationalError`/`InterfaceError`, a lost connection,
  PostgreSQL SQLSTATE classes 08 and 57): kind "database_unavailable", "please call the
  experimenter", retry;
- a value the database refused (`DataError`, e.g. a NUL byte PostgreSQL cannot store in text;
  the engine strips NULs before the database, this is the net under it): kind "bad_input";
- a session that no longer exists (`LookupError`: deleted by the experimenter): "session_gone";
- a protocol or questionnaire file that cannot be read (YAML errors): kind "protocol";
- a refusal by `db` (a `ValueError` of `db.errors`: e.g. `TargetFinished`, `AttemptLimitReached`,
  `ActionKeyReused`): kind "refused", the page shows the current step;
- anything else: kind "internal", "please call the experimenter".
"""

from __future__ import annotations

from typing import Optional

CALL = "Please call the experimenter."
KEPT = "Everything you did before is saved; you can repeat this action once the problem is fixed."

MESSAGES = {
    "disk_full": f"Your last action could not be saved: the study computer's disk is full. {CALL} {KEPT}",
    "database_unavailable": f"Your last action could not be saved: the study database cannot be reached. {CALL} {KEPT}",
    "bad_input": "Your answer contains characters that cannot be saved. Please remove them and try again "
                 "(nothing of this answer was saved).",
    "session_gone": "This session no longer exists. Please speak to the experimenter.",
    "protocol": f"The study's set-up files cannot be read, so this step cannot be shown. {CALL}",
    "refused": "This action could not be recorded (the session may have moved on, perhaps in another window). "
               "The page now shows the current step.",
    "internal": f"Something went wrong on the study computer. {CALL} {KEPT}",
}
RETRYABLE = frozenset({"disk_full", "database_unavailable", "internal"})


class EngineError(ValueError):
    """A refused action or an unusable session (bad token, missing models, bad input, wrong step,
    disk full, database unavailable, …): the one error type a participant action raises.

    `str(error)`: the message for the participant. `kind`: a short machine-readable reason (e.g.
    "bad_token", "outside_square", "stale_step", "disk_full"). `detail`: what the events log gets
    (defaults to the message). `retry`: the same action may succeed when repeated later.
    """

    def __init__(self, message: str, kind: str = "error", *, detail: Optional[str] = None, retry: bool = False):
        super().__init__(message)
        self.kind = kind
        self.detail = detail if detail is not None else message
        self.retry = retry


def kind_of(exc: BaseException) -> str:
    """The kind (see the module doc) of a failure that is not an EngineError."""
    from db.session import failure_kind  # the database's own errors are db's to read

    kind = failure_kind(exc)
    if kind is not None:
        return kind
    try:
        import yaml
        seen, e = set(), exc
        while e is not None and id(e) not in seen:
            if isinstance(e, yaml.YAMLError):
                return "protocol"
            seen.add(id(e))
            e = e.__cause__ or e.__context__
    except ImportError:  # pragma: no cover - yaml is a dependency
        pass
    if isinstance(exc, LookupError) and not isinstance(exc, (KeyError, IndexError)):
        return "session_gone"  # db.study_sessions.load_session_state: the session was deleted
    if isinstance(exc, ValueError):
        return "refused"
    return "internal"


def from_exception(exc: BaseException) -> EngineError:
    """The EngineError for any failure of a participant action (an EngineError is returned as is)."""
    if isinstance(exc, EngineError):
        return exc
    kind = kind_of(exc)
    detail = strip_nul(f"{type(exc).__name__}: {' '.join(str(exc).split())}")[:2000]
    return EngineError(MESSAGES[kind], kind, detail=detail, retry=kind in RETRYABLE)


def strip_nul(text: str) -> str:
    """`text` without NUL bytes (PostgreSQL cannot store them in text; they carry no meaning)."""
    return text.replace("\x00", "")
