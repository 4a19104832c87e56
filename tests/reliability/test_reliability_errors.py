"""Issue 19 D3: every failure of a participant action leaves the engine as one `EngineError` with a
message for the participant and the detail in the events log; disk full and database unavailable
say "please call the experimenter" and the action can be repeated without loss.

Before the fix the engine let out the raw exceptions: ValueError("target N is already finished"),
ValueError("action_key … already used"), sqlalchemy OperationalError ("database or disk is full"),
PostgreSQL's NUL-byte DataError, yaml errors."""

from __future__ import annotations

import errno
import logging
import sqlite3
import subprocess
from pathlib import Path

import pytest
import yaml
from sqlalchemy import func, select
from sqlalchemy.exc import DataError, OperationalError

from db import models as m
from db import enrollment, event_log, questionnaires, recording, study_sessions
from db.models import utcnow
from db.session import init_db, session_scope
from study.engine import EngineError, SessionEngine
from study.engine.errors import MESSAGES, from_exception
from study.protocols import load_protocol
from study_fakes import fake_driving_resources, fake_robot_resources

CALL = "Please call the experimenter"


@pytest.fixture()
def db(tmp_path: Path):
    engine = init_db(f"sqlite:///{tmp_path / 'errors.sqlite'}")
    for sid in ("driving", "robot"):
        p = load_protocol(sid)
        enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    yield engine
    engine.dispose()


def _at_target(db, study: str = "driving", code: str = "E01") -> SessionEngine:
    reg = enrollment.register_participant(db, code, study, now=utcnow())
    res = fake_driving_resources(grid=(6, 5)) if study == "driving" else fake_robot_resources()
    eng = SessionEngine.open(db, reg.token, resources=res)
    eng.accept_consent()
    eng.finish_instructions()
    return eng


def _miss(t) -> tuple[float, float]:
    """A click far from the target in both dimensions (the fake model is linear: fakes.py)."""
    z = ((t.style[0] - 71.5) / 30.0, (t.style[1] - 20.0) / 10.0)
    return (-0.95 if z[0] > 0 else 0.95, -0.95 if z[1] > 0 else 0.95)


def _count(db, model) -> int:
    with session_scope(db, read_only=True) as s:
        return s.scalar(select(func.count()).select_from(model))


def _errors(db) -> list[tuple[str, dict]]:
    with session_scope(db, read_only=True) as s:
        return [(e.message, e.payload or {}) for e in s.scalars(select(m.Event).where(m.Event.kind == "error"))]


def _op_error(text: str) -> OperationalError:
    return OperationalError("INSERT INTO attempts ...", {}, sqlite3.OperationalError(text))


class _PgNul(Exception):
    sqlstate = "22021"  # character_not_in_repertoire: psycopg's "cannot contain NUL (0x00) bytes"


FAILURES = {
    "disk full (SQLite)": (_op_error("database or disk is full"), "disk_full", True),
    "disk full (OSError)": (OSError(errno.ENOSPC, "No space left on device"), "disk_full", True),
    "database unavailable": (_op_error("unable to open database file"), "database_unavailable", True),
    "NUL DataError (PostgreSQL)": (DataError("INSERT ...", {}, _PgNul("PostgreSQL text fields cannot contain NUL (0x00) bytes")),
                                   "bad_input", False),
    "target already finished": (ValueError("target 7 is already finished (succeeded)"), "refused", False),
    "action_key already used": (ValueError("action_key 'k' was already used on target 3"), "refused", False),
    "YAML error": (yaml.YAMLError("while parsing a block mapping, line 3, column 1"), "protocol", False),
    "anything else": (RuntimeError("boom"), "internal", True),
}


@pytest.mark.parametrize("name", list(FAILURES))
def test_every_failure_of_a_click_is_one_engine_error_and_the_click_can_be_repeated(db, monkeypatch, name) -> None:
    exc, kind, retry = FAILURES[name]
    eng = _at_target(db)
    t = eng.step().target
    eng.click((0.5, 0.5), action_key="first", target_id=t.target_id)  # acknowledged before the failure
    real = recording.record_attempt

    def failing(*args, **kwargs):
        raise exc

    monkeypatch.setattr(recording, "record_attempt", failing)
    with pytest.raises(EngineError) as info:
        eng.click((0.4, 0.4), action_key="second", target_id=t.target_id)
    err = info.value
    assert (err.kind, err.retry) == (kind, retry) and str(err) == MESSAGES[kind]
    assert str(exc).split()[0] not in str(err) or kind == "bad_input"  # no raw message for the participant
    if kind in ("disk_full", "database_unavailable", "internal"):
        assert CALL in str(err) and "repeat this action" in str(err)
    message, payload = _errors(db)[-1]  # the detail is in the events log
    assert payload["reason"] == kind and payload["action"] == "click" and type(exc).__name__ in message
    monkeypatch.setattr(recording, "record_attempt", real)
    result = eng.click((0.4, 0.4), action_key="second", target_id=t.target_id)  # the same action again
    assert not result.duplicate and result.attempt.number == 2
    assert eng.click((0.4, 0.4), action_key="second", target_id=t.target_id).duplicate
    assert _count(db, m.Attempt) == 2  # nothing lost, nothing doubled


def test_a_failure_the_events_log_cannot_take_goes_to_the_python_log(db, monkeypatch, caplog) -> None:
    eng = _at_target(db)
    t = eng.step().target
    full = _op_error("database or disk is full")

    def failing(*args, **kwargs):
        raise full

    monkeypatch.setattr(recording, "record_attempt", failing)
    monkeypatch.setattr(event_log, "log_event", failing)
    with caplog.at_level(logging.ERROR, logger="study.engine"):
        with pytest.raises(EngineError) as info:
            eng.click((0.1, 0.1), action_key="k", target_id=t.target_id)
    assert info.value.kind == "disk_full"
    assert any("disk_full" in r.getMessage() and "database or disk is full" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize("action", ["step", "slider", "submit_questionnaire", "accept_consent"])
def test_every_participant_action_is_guarded(db, monkeypatch, action) -> None:
    eng = _at_target(db, "robot" if action == "slider" else "driving")
    t = eng.step().target

    def unavailable(*args, **kwargs):
        raise _op_error("server closed the connection unexpectedly")

    monkeypatch.setattr(study_sessions, "load_session_state", unavailable)
    call = {
        "step": lambda: eng.step(),
        "slider": lambda: eng.slider(0.0, t.task, False, action_key="s", target_id=t.target_id),
        "submit_questionnaire": lambda: eng.submit_questionnaire("pecan", {"x": 1}),
        "accept_consent": lambda: eng.accept_consent(),
    }[action]
    with pytest.raises(EngineError) as info:
        call()
    assert info.value.kind == "database_unavailable" and CALL in str(info.value)


def test_opening_a_session_on_an_unreachable_database_is_an_engine_error(monkeypatch) -> None:
    monkeypatch.setenv("PECAN_STUDY_TOKEN_KEY", "k" * 40)  # no key file for a server database in the repo
    url = "postgresql+psycopg://nobody@127.0.0.1:1/none?connect_timeout=2"  # nothing listens on port 1
    with pytest.raises(EngineError) as info:
        SessionEngine.open(url, "some-token", resources=fake_driving_resources(grid=(6, 5)))
    assert info.value.kind == "database_unavailable" and CALL in str(info.value)


def test_a_deleted_session_is_an_engine_error(db) -> None:
    eng = _at_target(db)
    enrollment.delete_participant(db, "E01", now=utcnow())
    with pytest.raises(EngineError) as info:
        eng.step()
    assert info.value.kind == "session_gone"


def test_a_nul_byte_in_free_text_is_stripped_before_the_database(db) -> None:
    eng = _at_target(db)
    t = eng.step().target
    x = ((t.style[0] - 71.5) / 30.0, (t.style[1] - 20.0) / 10.0)
    eng.click(x, action_key="hit", target_id=t.target_id)
    step = eng.step()
    assert step.kind == "questionnaire"
    answers = {item: 4 for item, _, _ in step.items}
    opens = {q: "fine\x00 really\x00" for q, _ in step.open_questions}
    assert opens, "the driving questionnaire has an open question"
    assert eng.submit_questionnaire(step.method, answers, opens).kind != "questionnaire"  # not stuck
    _, stored = questionnaires.questionnaire_answers(db, eng.session_id, step.method)
    assert set(stored.values()) == {"fine really"}
    # the database layer refuses NUL for every other caller (the same on SQLite and PostgreSQL)
    with pytest.raises(ValueError, match="NUL"):
        questionnaires.save_open_answer(db, eng.session_id, "final", "comments", "a\x00b", now=utcnow())


def test_from_exception_keeps_an_engine_error_and_strips_nul_from_the_detail() -> None:
    e = EngineError("shown", "stale_step")
    assert from_exception(e) is e
    assert "\x00" not in from_exception(RuntimeError("a\x00b")).detail


def test_a_really_full_disk_refuses_a_click_and_the_same_click_succeeds_after(tmp_path: Path) -> None:
    """On a 4 MB tmpfs (root with CAP_SYS_ADMIN; skipped otherwise): the disk fills during a
    session, the click is refused with "please call the experimenter", and the same click (same
    action key) is recorded once when space is freed; no acknowledged attempt is lost."""
    mount = tmp_path / "disk"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m,mode=0700", "tmpfs", str(mount)],
                          capture_output=True, text=True, timeout=30)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({done.stderr.strip()}); needs root with CAP_SYS_ADMIN")
    try:
        engine = init_db(f"sqlite:///{mount / 'study.sqlite'}")
        p = load_protocol("driving")
        enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
        eng = _at_target(engine)
        t = eng.step().target
        for i in range(3):
            eng.click(_miss(t), action_key=f"ok{i}", target_id=t.target_id)
        filler = mount / "filler"
        with filler.open("wb") as fh:
            try:
                while True:
                    fh.write(b"\0" * 65536)
                    fh.flush()
            except OSError as exc:
                assert exc.errno == errno.ENOSPC
        refused = None
        for i in range(300):  # until the WAL needs a new page
            try:
                t = eng.step().target
                eng.click(_miss(t), action_key=f"big{i}", target_id=t.target_id)
            except EngineError as exc:
                refused = (exc, f"big{i}")
                break
        assert refused is not None, "the full disk never refused a write"
        err, key = refused
        assert err.kind == "disk_full" and CALL in str(err) and err.retry
        kept = _count(engine, m.Attempt)
        filler.unlink()
        t = eng.step().target
        again = eng.click(_miss(t), action_key=key, target_id=t.target_id)
        assert not again.duplicate and _count(engine, m.Attempt) == kept + 1
        assert eng.click(_miss(t), action_key=key, target_id=t.target_id).duplicate
        with session_scope(engine, read_only=True) as s:
            keys = set(s.scalars(select(m.Attempt.action_key)))
        assert {"ok0", "ok1", "ok2", key} <= keys
        engine.dispose()
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True, timeout=30)
