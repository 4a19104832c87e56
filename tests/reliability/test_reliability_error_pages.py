"""Issue 19 D3 in the app (Streamlit AppTest, fake models): every participant page shows a failure
as a message, never a traceback or a raw database message; disk full / database unavailable say
"please call the experimenter" and the same action works when repeated. Also item 3: a stale
view's questionnaire shows "this session continues in another window"."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
from sqlalchemy import func, select
from sqlalchemy.exc import OperationalError
from streamlit.testing.v1 import AppTest

from db import models as m
from db import enrollment, questionnaires, recording, study_sessions
from db.models import utcnow
from db.session import init_db, session_scope
from study.app import auth, dev
from study.engine import SessionEngine
from study.protocols import load_protocol
from study_fakes import FAKES_APP, fake_driving_resources, fake_robot_resources

MAIN = str(Path(__file__).resolve().parents[2] / "study" / "app" / "main.py")
CALL = "Please call the experimenter"
RAW = "database or disk is full"


@pytest.fixture()
def app_db(tmp_path: Path, monkeypatch):
    url = f"sqlite:///{tmp_path / 'app.sqlite'}"
    monkeypatch.setenv("PECAN_STUDY_DB_URL", url)
    monkeypatch.setenv(dev.ENV, FAKES_APP)
    monkeypatch.setenv("PECAN_STUDY_ADMIN_PASSWORD", "secret-pw-0123")
    monkeypatch.setenv("PECAN_STUDY_ADMIN_HASH_FILE", str(tmp_path / "admin.hash"))
    dev.clear_cache()
    auth.BAD_TOKENS.reset()
    engine = init_db(url)
    for sid in ("robot", "driving"):
        p = load_protocol(sid)
        enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    yield engine
    dev.clear_cache()
    engine.dispose()


def _app(token: str) -> AppTest:
    """The app for `token`, past the result pages of targets ended from outside it (they wait for
    Continue)."""
    at = AppTest.from_file(MAIN, default_timeout=60)
    at.query_params["token"] = token
    at.run()
    while go := [b for b in at.button if b.key and b.key.startswith("ended_go_")]:
        go[0].click().run()
    return at


def _full(*args, **kwargs):
    raise OperationalError("INSERT INTO attempts ...", {}, sqlite3.OperationalError(RAW))


def _shown(at: AppTest) -> str:
    return "\n".join(str(e.value) for kind in ("error", "warning", "markdown", "title", "subheader")
                     for e in getattr(at, kind))


def _assert_call_page(at: AppTest) -> None:
    assert not at.exception, at.exception
    errors = "\n".join(e.value for e in at.error)
    assert CALL in errors and RAW not in _shown(at) and "Traceback" not in _shown(at)
    assert any(b.key == "retry_after_error" for b in at.button)


def _attempts(db) -> int:
    with session_scope(db, read_only=True) as s:
        return s.scalar(select(func.count()).select_from(m.Attempt))


def _participant(db, study: str, code: str, second: bool = False) -> tuple[str, SessionEngine]:
    if second:  # the second enrollment gets the other condition order
        enrollment.register_participant(db, code + "x", study, now=utcnow())
    reg = enrollment.register_participant(db, code, study, now=utcnow())
    res = fake_robot_resources() if study == "robot" else fake_driving_resources()
    obs = SessionEngine.open(db, reg.token, resources=res)
    obs.accept_consent()
    obs.finish_instructions()
    return reg.token, obs


def test_square_click_on_a_full_disk_then_again(app_db, monkeypatch) -> None:
    token, obs = _participant(app_db, "driving", "S01")
    at = _app(token)
    t = obs.step().target
    assert t.interface == "square"
    real = recording.record_attempt
    monkeypatch.setattr(recording, "record_attempt", _full)
    at.session_state[f"sq-{t.target_id}-0-inject"] = (0.95, -0.95)
    at.run()
    _assert_call_page(at)
    assert _attempts(app_db) == 0
    monkeypatch.setattr(recording, "record_attempt", real)
    at.session_state[f"sq-{t.target_id}-0-inject"] = (0.95, -0.95)  # the participant clicks again
    at.run()
    assert not at.exception and not at.error and _attempts(app_db) == 1
    at.run()
    assert _attempts(app_db) == 1


def test_slider_execute_on_a_full_disk_then_again(app_db, monkeypatch) -> None:
    token, obs = _participant(app_db, "robot", "R01")
    at = _app(token)
    t = obs.step().target
    real = recording.record_attempt
    monkeypatch.setattr(recording, "record_attempt", _full)
    at.button(key=f"ex-{t.target_id}-0").click().run()
    assert not at.exception
    errors = "\n".join(e.value for e in at.error)
    assert CALL in errors and RAW not in _shown(at)
    monkeypatch.setattr(recording, "record_attempt", real)
    at.button(key=f"ex-{t.target_id}-0").click().run()
    assert not at.exception and not at.error and _attempts(app_db) == 1


def test_comparison_answer_on_a_full_disk_then_again(app_db, monkeypatch) -> None:
    token, obs = _participant(app_db, "driving", "Q01", second=True)
    t = obs.step().target
    assert t.interface == "queries"
    at = _app(token)
    real = recording.record_attempt
    monkeypatch.setattr(recording, "record_attempt", _full)
    at.button(key=f"pref-{t.target_id}-0-A").click().run()
    assert not at.exception
    assert CALL in "\n".join(e.value for e in at.error) and RAW not in _shown(at)
    monkeypatch.setattr(recording, "record_attempt", real)
    at.button(key=f"pref-{t.target_id}-0-A").click().run()
    assert not at.exception and not at.error and _attempts(app_db) == 1


def test_consent_with_the_database_unavailable_then_again(app_db, monkeypatch) -> None:
    reg = enrollment.register_participant(app_db, "C01", "driving", now=utcnow())
    at = _app(reg.token)
    real = study_sessions.record_consent

    def unavailable(*args, **kwargs):
        raise OperationalError("UPDATE sessions ...", {}, sqlite3.OperationalError("unable to open database file"))

    monkeypatch.setattr(study_sessions, "record_consent", unavailable)
    at.checkbox(key="consent_box").check().run()
    at.button(key="consent_go").click().run()
    _assert_call_page(at)
    assert "unable to open" not in _shown(at)
    monkeypatch.setattr(study_sessions, "record_consent", real)
    at.button(key="consent_go").click().run()
    assert not at.exception and "Instructions" in _shown(at)


def test_the_link_check_with_the_database_unavailable(app_db, monkeypatch) -> None:
    reg = enrollment.register_participant(app_db, "L01", "driving", now=utcnow())

    def unavailable(*args, **kwargs):
        raise OperationalError("SELECT ...", {}, sqlite3.OperationalError("unable to open database file"))

    monkeypatch.setattr(study_sessions, "get_session_by_token", unavailable)
    at = _app(reg.token)
    _assert_call_page(at)


def test_an_unexpected_page_failure_is_a_message_and_an_event(app_db, monkeypatch) -> None:
    from study.app import page_square

    token, obs = _participant(app_db, "driving", "U01")

    def broken(*args, **kwargs):
        raise KeyError("corner")

    monkeypatch.setattr(page_square, "corners", broken)
    at = _app(token)
    _assert_call_page(at)
    assert "KeyError" not in _shown(at)
    with session_scope(app_db, read_only=True) as s:
        events = [(e.message, e.payload) for e in s.scalars(select(m.Event).where(m.Event.kind == "error"))]
    assert any("KeyError" in msg and p["reason"] == "internal" for msg, p in events)


def _to_questionnaire(db, code: str) -> tuple[str, SessionEngine]:
    token, obs = _participant(db, "driving", code)
    t = obs.step().target
    obs.click(((t.style[0] - 71.5) / 30.0, (t.style[1] - 20.0) / 10.0), action_key="hit", target_id=t.target_id)
    assert obs.step().kind == "questionnaire"
    return token, obs


def _fill(at: AppTest, step, value: int, text: str) -> None:
    for item, _, _ in step.items:
        at.radio(key=f"q-{step.method}-{item}").set_value(value)
    for qid, _ in step.open_questions:
        at.text_area(key=f"o-{step.method}-{qid}").input(text)


def test_questionnaire_with_a_nul_byte_and_a_full_disk(app_db, monkeypatch) -> None:
    token, obs = _to_questionnaire(app_db, "N01")
    step = obs.step()
    at = _app(token)
    _fill(at, step, 3, "ok\x00 then")
    real = questionnaires.submit_questionnaire
    monkeypatch.setattr(questionnaires, "submit_questionnaire", _full)
    next(b for b in at.button if b.label == "Submit").click().run()
    assert not at.exception and CALL in "\n".join(e.value for e in at.error)
    assert obs.step().kind == "questionnaire"
    monkeypatch.setattr(questionnaires, "submit_questionnaire", real)
    next(b for b in at.button if b.label == "Submit").click().run()  # the answers are still on the page
    assert not at.exception and not at.error
    likert, opens = questionnaires.questionnaire_answers(app_db, obs.session_id, step.method)
    assert set(likert.values()) == {3} and set(opens.values()) == {"ok then"}
    assert obs.step().kind != "questionnaire"


def test_a_stale_views_questionnaire_says_the_session_continues_elsewhere(app_db) -> None:
    """Item 3: two windows on the questionnaire; A submits, then B submits other answers: B shows
    "this session continues in another window" above the current step, nothing of B is saved."""
    token, obs = _to_questionnaire(app_db, "V01")
    step = obs.step()
    a, b = _app(token), _app(token)
    _fill(a, step, 2, "from A")
    _fill(b, step, 6, "from B")
    next(x for x in a.button if x.label == "Submit").click().run()
    assert not a.exception and obs.step().kind != "questionnaire"
    next(x for x in b.button if x.label == "Submit").click().run()
    assert not b.exception and not b.error
    assert "continues in another window" in "\n".join(w.value for w in b.warning)
    likert, opens = questionnaires.questionnaire_answers(app_db, obs.session_id, step.method)
    assert set(likert.values()) == {2} and set(opens.values()) == {"from A"}
    assert f"Questions about {step.label}" not in _shown(b)  # B now shows the current step


def test_a_stale_views_square_click_says_the_session_continues_elsewhere(app_db) -> None:
    """The square's click arrives as chart state in the next run: a view whose target another
    window finished shows the notice (before: the click was dropped silently); a view whose click
    meets the other window's click under the same key (same target, same click number) too."""
    from study.app.page_square import click_key

    token, obs = _participant(app_db, "driving", "W01")
    t = obs.step().target
    b = _app(token)
    obs.click((0.9, 0.9), action_key=click_key(obs, t.target_id, 0), target_id=t.target_id)  # window A
    b.session_state[f"sq-{t.target_id}-0-inject"] = (-0.5, 0.5)  # B's first click, the same key
    b.run()
    assert not b.exception and "continues there" in "\n".join(w.value for w in b.warning)
    assert _attempts(app_db) == 1
    hit = ((t.style[0] - 71.5) / 30.0, (t.style[1] - 20.0) / 10.0)
    obs.click(hit, action_key="A-hit", target_id=t.target_id)  # window A reaches the target
    assert obs.step().kind == "questionnaire"
    b.session_state[f"sq-{t.target_id}-1-inject"] = (0.0, 0.0)  # B clicks its stale square
    b.run()
    assert not b.exception and "continues there" in "\n".join(w.value for w in b.warning)
    # the target's result page waits for Continue (also in the other window), then the current step
    assert _attempts(app_db) == 2 and "Target reached!" in _shown(b)
    next(x for x in b.button if x.key and x.key.startswith("ended_go_")).click().run()
    assert "Questions about" in _shown(b)


def test_an_open_tab_when_the_database_goes_away(app_db, monkeypatch) -> None:
    """The open tab re-checks its link on every run: a database that cannot be reached then is the
    "please call the experimenter" page, and the tab works again when it is back."""
    token, obs = _participant(app_db, "driving", "G01")
    at = _app(token)
    assert not at.exception and not at.error
    real = study_sessions.session_id_for_token

    def unavailable(*args, **kwargs):
        raise OperationalError("SELECT ...", {}, sqlite3.OperationalError("unable to open database file"))

    monkeypatch.setattr(study_sessions, "session_id_for_token", unavailable)
    at.run()
    _assert_call_page(at)
    monkeypatch.setattr(study_sessions, "session_id_for_token", real)
    at.button(key="retry_after_error").click().run()
    assert not at.exception and not at.error and "target 1 of 1" in _shown(at)
