"""Issue 17: every participant page comes back after a reload (a new browser session) from the
database — the result page of an ended target, the last result's clips, a partly answered
questionnaire — and the browser's times reach the attempt (AppTest, fake models)."""

from __future__ import annotations

from pathlib import Path

import pytest
from sqlalchemy import select
from streamlit.testing.v1 import AppTest

from db import models as m
from db import enrollment, questionnaires
from db.models import utcnow
from db.session import init_db, session_scope
from study.app import dev, page_slider
from study.engine import SessionEngine
from study.protocols import load_protocol
from study_fakes import FAKES_APP, fake_driving_resources, fake_robot_resources

MAIN = str(Path(__file__).resolve().parents[3] / "study" / "app" / "main.py")


@pytest.fixture()
def app_env(tmp_path: Path, monkeypatch):
    url = f"sqlite:///{tmp_path / 'app.sqlite'}"
    monkeypatch.setenv("PECAN_STUDY_DB_URL", url)
    monkeypatch.setenv(dev.ENV, FAKES_APP)
    monkeypatch.setenv("PECAN_STUDY_ADMIN_PASSWORD", "secret-pw-0123")
    monkeypatch.setenv("PECAN_STUDY_ADMIN_HASH_FILE", str(tmp_path / "admin.hash"))
    dev.clear_cache()
    engine = init_db(url)
    for sid in ("robot", "driving"):
        p = load_protocol(sid)
        enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    yield engine
    dev.clear_cache()
    engine.dispose()


def _app(token: str) -> AppTest:
    at = AppTest.from_file(MAIN, default_timeout=60)
    at.query_params["token"] = token
    return at.run()


def _titles(at: AppTest) -> list[str]:
    return [t.value for t in at.title]


def _texts(at: AppTest) -> str:
    return "\n".join(str(e.value) for kind in ("title", "subheader", "markdown", "caption") for e in getattr(at, kind))


def _images(at: AppTest) -> int:
    return len(at.get("image"))


def _driving_at_square(engine, code: str) -> tuple[SessionEngine, str]:
    reg = enrollment.register_participant(engine, code, "driving", now=utcnow())  # first enrollment: PECAN first
    obs = SessionEngine.open(engine, reg.token, resources=fake_driving_resources())
    obs.accept_consent(); obs.finish_instructions()
    while obs.step().target.block_kind == "practice":
        obs.skip_practice()
    assert obs.step().target.interface == "square"
    return obs, reg.token


def _reaching(t) -> tuple[float, float]:
    """The fakes' click that reaches target t (they decode z to 71.5 + 30 zx km/h, 20 + 10 zy ft)."""
    return ((t.style[0] - 71.5) / 30.0, (t.style[1] - 20.0) / 10.0)


def test_a_reload_on_target_reached_keeps_the_page_and_its_clips_until_continue(app_env) -> None:
    obs, token = _driving_at_square(app_env, "RL01")
    t = obs.step().target
    at = _app(token)
    at.session_state[f"sq-{t.target_id}-0-inject"] = _reaching(t)
    at.run()
    assert "Target reached!" in _titles(at)
    shown = _images(at)
    assert shown >= 2  # both tasks' clips

    again = _app(token)  # a reload: a new browser session, nothing but the database
    assert "Target reached!" in _titles(again) and _images(again) == shown
    assert "Your click 1" in _texts(again) and "✓" in _texts(again)
    next(b for b in again.button if b.key.startswith("ended_go_")).click().run()
    assert "Target reached!" not in _titles(again)
    assert "Target reached!" not in _titles(_app(token))  # Continue is remembered
    with session_scope(app_env, read_only=True) as s:
        assert s.scalar(select(m.Event.payload).where(m.Event.kind == "result_continued")) == {"target_id": t.target_id}


def test_a_reload_mid_target_shows_the_last_results_clips_again(app_env) -> None:
    obs, token = _driving_at_square(app_env, "RL02")
    t = obs.step().target
    at = _app(token)
    corner_clips = _images(at)
    at.session_state[f"sq-{t.target_id}-0-inject"] = (0.95, -0.95)  # far from any target of the fakes
    at.run()
    assert "Your click 1" in _texts(at)
    again = _app(token)
    assert "Your click 1" in _texts(again)
    assert _images(again) == 2 and corner_clips == 8  # the click's two clips, not text only


def _robot_at_questionnaire(engine, code: str) -> tuple[SessionEngine, str]:
    reg = enrollment.register_participant(engine, code, "robot", now=utcnow())
    obs = SessionEngine.open(engine, reg.token, resources=fake_robot_resources())
    obs.accept_consent(); obs.finish_instructions()
    for _ in range(200):
        step = obs.step()
        if step.kind == "questionnaire":
            return obs, reg.token
        t = step.target
        if t.block_kind == "practice":
            obs.skip_practice()
            continue
        v = (t.style[0] - 20.5 - (2.0 if step.method == "segma" else 0.0)) / 15.0
        obs.slider(max(-1.0, min(1.0, v)), t.task, False, action_key=f"{t.target_id}:{t.real_attempts}")
    raise AssertionError("no questionnaire reached")


def test_a_partly_answered_questionnaire_survives_a_reload(app_env) -> None:
    obs, token = _robot_at_questionnaire(app_env, "RL03")
    step = obs.step()
    at = _app(token)
    while any(b.key and b.key.startswith("ended_go_") for b in at.button):
        next(b for b in at.button if b.key.startswith("ended_go_")).click().run()
    first, second = step.items[0][0], step.items[1][0]
    at.radio(key=f"q-{step.method}-{first}").set_value(6).run()
    at.radio(key=f"q-{step.method}-{second}").set_value(2).run()
    at.radio(key=f"q-{step.method}-{first}").set_value(3).run()  # changed: the latest answer counts
    if step.open_questions:
        qid = step.open_questions[0][0]
        at.text_area(key=f"o-{step.method}-{qid}").input("half a thought").run()

    again = _app(token)
    assert again.radio(key=f"q-{step.method}-{first}").value == 3
    assert again.radio(key=f"q-{step.method}-{second}").value == 2
    if step.open_questions:
        assert again.text_area(key=f"o-{step.method}-{qid}").value == "half a thought"
    assert obs.step().kind == "questionnaire" and step.method not in obs.state.questionnaires  # drafts are not answers
    for item, _, _ in step.items:
        if again.radio(key=f"q-{step.method}-{item}").value is None:
            again.radio(key=f"q-{step.method}-{item}").set_value(4)
    next(b for b in again.button if b.label == "Submit").click().run()
    answers, _ = questionnaires.questionnaire_answers(app_env, obs.session_id, step.method)
    assert answers[first] == 3 and answers[second] == 2 and len(answers) == len(step.items)


def test_the_browsers_times_give_the_decision_time(app_env) -> None:
    reg = enrollment.register_participant(app_env, "RL04", "robot", now=utcnow())
    obs = SessionEngine.open(app_env, reg.token, resources=fake_robot_resources())
    obs.accept_consent(); obs.finish_instructions()
    t = obs.step().target
    at = _app(reg.token)
    at.session_state[page_slider.clock_key(t.target_id)] = {
        "page": f"{t.target_id}:0", "label": "Execute", "shown_ms": 1.7e12, "acted_ms": 1.7e12 + 2345.5}
    at.button(key=f"ex-{t.target_id}-0").click().run()
    with session_scope(app_env, read_only=True) as s:
        a = s.scalars(select(m.Attempt)).one()
        assert (a.decision_time_ms, a.decision_time_source) == (2345.5, "browser")
        assert (a.browser_shown_ms, a.browser_acted_ms) == (1.7e12, 1.7e12 + 2345.5) and a.shown_at is not None
