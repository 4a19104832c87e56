"""The session engine's consent decline: the declined step, nothing recorded afterwards."""

from __future__ import annotations

from pathlib import Path

import pytest
from sqlalchemy import func, select

from db import models as m
from db import enrollment
from db.models import utcnow
from db.session import init_db, session_scope
from study.engine import EngineError, SessionEngine
from study.protocols import load_protocol
from study_fakes import fake_driving_resources


@pytest.fixture()
def db(tmp_path: Path):
    engine = init_db(f"sqlite:///{tmp_path / 'engine.sqlite'}")
    p = load_protocol("driving")
    enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    yield engine
    engine.dispose()


def _rows(engine) -> dict[str, int]:
    with session_scope(engine, read_only=True) as s:
        return {t.name: s.scalar(select(func.count()).select_from(t)) for t in m.Base.metadata.sorted_tables}


def _engine(db, code: str) -> SessionEngine:
    reg = enrollment.register_participant(db, code, "driving", now=utcnow())
    return SessionEngine.open(db, reg.token, resources=fake_driving_resources(grid=(6, 5)))


def test_decline_ends_the_session_and_nothing_is_recorded_afterwards(db) -> None:
    eng = _engine(db, "E01")
    assert eng.step().kind == "consent"
    assert eng.decline_consent().id == "declined"
    after = _rows(db)
    assert eng.accept_consent().kind == "declined"  # a later consent (another window) changes nothing
    assert eng.step().kind == "declined" and eng.decline_consent().kind == "declined"
    with pytest.raises(EngineError):
        eng.click((0.0, 0.0), action_key="k1")
    errors = _rows(db)["events"] - after["events"]
    with pytest.raises(EngineError):
        eng.finish_instructions()
    assert _rows(db)["events"] - after["events"] == errors + 1  # only the refusals' error events
    assert {k: v for k, v in _rows(db).items() if k != "events"} == {k: v for k, v in after.items() if k != "events"}
    with session_scope(db, read_only=True) as s:
        sess = s.scalar(select(m.Session))
        assert sess.status == "declined" and sess.current_step == "consent"


def test_decline_after_consent_changes_nothing(db) -> None:
    eng = _engine(db, "E02")
    eng.accept_consent()
    assert eng.decline_consent().kind == "instructions"
    with session_scope(db, read_only=True) as s:
        assert s.scalar(select(m.Session.status)) == "in_progress"
        assert s.scalar(select(func.count()).select_from(m.Event).where(m.Event.kind == "consent_declined")) == 0
