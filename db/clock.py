"""The clock: "now" as the project stamps it, one definition (issue 36 item 4).

Every timestamp the study writes is a timezone-aware UTC `datetime` at the system clock's
precision (microseconds): the column defaults of `db.models`, the session engine's default clock
(`study.engine.SessionEngine`), the app's clock (`study.app.context.now`), the CLI, the pilot.
Tests inject their own clock where a function takes one.
"""

from __future__ import annotations

import datetime as dt


def utcnow() -> dt.datetime:
    """The current time, timezone-aware UTC (microsecond precision)."""
    return dt.datetime.now(dt.timezone.utc)
