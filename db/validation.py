"""Checks on values handed to `db`'s write functions; each raises ValueError with a one-line message."""

from __future__ import annotations

import datetime as dt
import json
import math
import re
from collections.abc import Iterable
from numbers import Integral, Real
from typing import Any

from db.models import as_utc

LIKERT_MIN, LIKERT_MAX = 1, 7
# the largest value of an integer column (PostgreSQL `integer` is 32-bit; SQLite refuses > 2**63-1)
MAX_INTEGER = 2**31 - 1
# pseudonymous codes only: letters, digits, '.', '_' and '-' (no spaces, no '@'). Matched with
# fullmatch: `$` would also accept a trailing newline ("P02\n"), a code no one could type again.
_CODE_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")
_ID_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._:-]{0,63}")


def participant_code(code: Any) -> str:
    """A valid pseudonymous participant code (1–64 of letters, digits, '.', '_', '-')."""
    if not isinstance(code, str) or not _CODE_RE.fullmatch(code):
        raise ValueError(
            f"invalid participant code {code!r}: use 1-64 letters, digits, '.', '_' or '-' "
            "(a pseudonym, not a name or e-mail address)"
        )
    return code


def identifier(value: Any, what: str) -> str:
    """A short id (study, method, item, task): 1–64 of letters, digits, '.', '_', ':', '-'."""
    if not isinstance(value, str) or not _ID_RE.fullmatch(value):
        raise ValueError(f"invalid {what} {value!r}: use 1-64 letters, digits, '.', '_', ':' or '-'")
    return value


def one_of(value: Any, allowed: Iterable[str], what: str) -> str:
    """`value` if it is one of `allowed`."""
    allowed = tuple(allowed)
    if value not in allowed:
        raise ValueError(f"invalid {what} {value!r}; expected one of: {', '.join(allowed)}")
    return value


def integer(
    value: Any, what: str, minimum: int | None = None, optional: bool = False,
    maximum: int = MAX_INTEGER,
) -> int | None:
    """An integer (not a bool) in [`minimum`, `maximum`]; None allowed when `optional`.

    `maximum` defaults to MAX_INTEGER, the largest value every database column can hold, so an
    out-of-range id is refused here with a message instead of overflowing in the driver.
    """
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise ValueError(f"{what} must be an integer, got {value!r}")
    if minimum is not None and value < minimum:
        raise ValueError(f"{what} must be >= {minimum}, got {value}")
    if value > maximum or value < -MAX_INTEGER - 1:
        if value < 0:
            raise ValueError(f"{what} must be >= {-MAX_INTEGER - 1}, got {value}")
        raise ValueError(f"{what} must be <= {maximum}, got {value}")
    return int(value)


def number(value: Any, what: str, optional: bool = True, positive: bool = False) -> float | None:
    """A finite real number (None allowed when `optional`); strictly > 0 when `positive`."""
    if value is None:
        if optional:
            return None
        raise ValueError(f"{what} is required")
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
        raise ValueError(f"{what} must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"{what} must be > 0, got {value}")
    return float(value)


def flag(value: Any, what: str, optional: bool = False) -> bool | None:
    """A boolean (numpy booleans accepted); None allowed when `optional`."""
    if value is None and optional:
        return None
    if type(value).__name__ in ("bool", "bool_"):
        return bool(value)
    raise ValueError(f"{what} must be true or false, got {value!r}")


def likert(item_id: str, value: Any) -> int:
    """A Likert answer: an integer 1–7."""
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise ValueError(f"answer to {item_id!r} must be an integer 1-7, got {value!r}")
    if not LIKERT_MIN <= value <= LIKERT_MAX:
        raise ValueError(f"answer to {item_id!r} is {value}, outside the Likert range 1-7")
    return int(value)


def moment(now: Any) -> dt.datetime:
    """The `now` a write is stamped with: an aware UTC datetime (a naive one is taken as UTC)."""
    if not isinstance(now, dt.datetime):
        raise ValueError(f"now must be a datetime (UTC), got {now!r}")
    return as_utc(now)


def json_value(value: Any, what: str) -> None:
    """ValueError unless `value` can be stored as JSON (no NaN or infinity)."""
    try:
        json.dumps(value, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be JSON-serialisable: {exc}") from None
