"""The one clock (`db.clock.utcnow`): aware UTC at microsecond precision, and the clock of the
column defaults, the session engine, the app and the pilot."""

from __future__ import annotations

import datetime as dt
import inspect

from db import clock


def test_utcnow_is_aware_utc_and_current() -> None:
    before = dt.datetime.now(dt.timezone.utc)
    now = clock.utcnow()
    after = dt.datetime.now(dt.timezone.utc)
    assert now.tzinfo is dt.timezone.utc and now.utcoffset() == dt.timedelta(0)
    assert before <= now <= after
    assert now.isoformat().endswith("+00:00")  # the format every stored timestamp is read back in


def test_every_default_clock_is_the_one_clock() -> None:
    from db import models
    from study.app import context
    from study.engine.session import SessionEngine
    from study.simulated import pilot

    assert models.utcnow is clock.utcnow  # still importable from db.models
    assert pilot.utcnow is clock.utcnow  # a pilot run without an injected clock
    assert context.now is clock.utcnow
    for factory in (SessionEngine.__init__, SessionEngine.open):
        assert inspect.signature(factory).parameters["clock"].default is clock.utcnow
