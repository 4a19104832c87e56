"""D6: consent and practice_skipped are one transaction each (event + status): a failure at the
second statement leaves neither written, and the action can be retried."""

from __future__ import annotations

import contextlib
from pathlib import Path

import pytest
from sqlalchemy import event, func, select

from db import models as m
from db import enrollment
from db.models import utcnow
from db.session import init_db, session_scope
from db.values import CONSENT_EVENT
from study.engine import EngineError, SessionEngine
from study.protocols import load_protocol
from study_fakes import fake_driving_resources



@pytest.fixture()
def db(tmp_path: Path):
    engine = init_db(f"sqlite:///{tmp_path / 'atomic.sqlite'}")
    for sid in ("driving", "followup"):
        p = load_protocol(sid)
        enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    yield engine
    engine.dispose()


class Crash(RuntimeError):
    """The process dies here (stands in for a kill or a full disk at this statement)."""


@contextlib.contextmanager
def _crashes():
    """The crash reaches the caller as the engine's one error type (issue 19 D3), caused by it."""
    with pytest.raises(EngineError) as info:
        yield
    assert isinstance(info.value.__cause__, Crash) and info.value.retry, info.value


def _crash_at(engine, *needles: str):
    """Fail the first statement containing every needle (case-insensitive), once."""
    state = {"armed": True}

    def before(conn, cursor, statement, params, context, executemany):
        if state["armed"] and all(n.lower() in statement.lower() for n in needles):
            state["armed"] = False
            raise Crash(statement)

    event.listen(engine, "before_cursor_execute", before)
    return state


def _session(engine):
    with session_scope(engine, read_only=True) as s:
        sess = s.scalars(select(m.Session)).one()
        kinds = s.scalars(select(m.Event.kind).where(m.Event.session_id == sess.id)).all()
        return sess.status, sess.started_at, kinds


def _open(engine, study: str) -> SessionEngine:
    reg = enrollment.register_participant(engine, "P01", study, now=utcnow())
    return SessionEngine.open(engine, reg.token, resources=fake_driving_resources(grid=(6, 5)))


@pytest.mark.parametrize("needles", [("update", "sessions", "status"), ("insert", "events")])
def test_consent_is_event_and_status_together(db, needles) -> None:
    eng = _open(db, "driving")
    _crash_at(db, *needles)
    with _crashes():
        eng.accept_consent()
    status, started, kinds = _session(db)
    assert (status, started, CONSENT_EVENT in kinds) == ("registered", None, False), (status, started, kinds)
    assert eng.accept_consent().kind == "instructions"  # the retry starts the session once
    status, started, kinds = _session(db)
    assert status == "in_progress" and started is not None and kinds.count(CONSENT_EVENT) == 1


@pytest.mark.parametrize("needles", [("insert", "events"), ("update", "blocks")])
def test_practice_skip_is_block_end_and_event_together(db, needles) -> None:
    eng = _open(db, "followup")
    eng.accept_consent()
    eng.finish_instructions()
    step = eng.step()
    assert step.target.block_kind == "practice"
    _crash_at(db, *needles)
    with _crashes():
        eng.skip_practice()
    with session_scope(db, read_only=True) as s:
        block = s.get(m.Block, step.target.block_id)
        assert (block.ended_at, block.skipped) == (None, False)
    assert "practice_skipped" not in _session(db)[2]
    assert eng.skip_practice().target.block_kind == "test"  # the retry skips it once
    with session_scope(db, read_only=True) as s:
        block = s.get(m.Block, step.target.block_id)
        assert block.ended_at is not None and block.skipped
    assert _session(db)[2].count("practice_skipped") == 1


def _to_final(eng: SessionEngine) -> None:
    """Play a driving session on the fakes up to its final page."""
    import numpy as np

    for _ in range(200):
        step = eng.step()
        if step.kind == "final":
            return
        if step.kind == "consent":
            eng.accept_consent()
        elif step.kind == "instructions":
            eng.finish_instructions()
        elif step.kind == "questionnaire":
            eng.submit_questionnaire(step.method, {i: 4 for i, _, _ in step.items})
        elif step.target.interface == "square":
            s = step.target.style
            eng.click(((s[0] - 71.5) / 30.0, (s[1] - 20.0) / 10.0), action_key=f"{step.id}-{step.target.real_attempts}")
        else:
            q, t = eng.next_query(), step.target
            d = [np.hypot((x[0] - t.style[0]) / 60, (x[1] - t.style[1]) / 20) for x in (q.style_a, q.style_b)]
            eng.answer_query(int(d[1] < d[0]), action_key=f"{step.id}-{t.real_attempts}")
    raise AssertionError("the session did not reach its final page")


@pytest.mark.parametrize("needles", [("update", "sessions", "status"), ("insert", "open_answers")])
def test_final_answers_and_completion_are_one_transaction(db, needles) -> None:
    eng = _open(db, "driving")
    _to_final(eng)
    with session_scope(db, read_only=True) as s:
        before = s.scalar(select(func.count()).select_from(m.OpenAnswer))
    _crash_at(db, *needles)
    with _crashes():
        eng.submit_final("pecan", "thanks")
    with session_scope(db, read_only=True) as s:
        assert s.scalar(select(func.count()).select_from(m.OpenAnswer)) == before
        sess = s.scalars(select(m.Session)).one()
        assert (sess.status, sess.ended_at) == ("in_progress", None)
    assert eng.submit_final("pecan", "thanks").kind == "done"  # the retry completes it once
    assert eng.submit_final("pecan", "thanks").kind == "done"  # the same again (a double submit): nothing
    with pytest.raises(EngineError) as info:  # other answers later (another view): refused, nothing changed
        eng.submit_final("aprel", "changed my mind")
    assert info.value.kind == "already_submitted"
    with session_scope(db, read_only=True) as s:
        finals = dict(s.execute(select(m.OpenAnswer.question_id, m.OpenAnswer.text).where(m.OpenAnswer.method == "final")).all())
        assert "thanks" in finals.values() and "pecan" in finals.values() and len(finals) == 2
        assert s.scalars(select(m.Session)).one().status == "completed"
