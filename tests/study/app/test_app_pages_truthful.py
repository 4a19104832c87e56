"""Pages that cannot lie (issue 33 item 5), in Streamlit's AppTest with the tests' fake models: the
server's shown_at is when the page was shown, missing questionnaire answers are marked, the
withdrawn page speaks to online participants, a second view's final answers get the notice."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import pytest
from sqlalchemy import select
from streamlit.testing.v1 import AppTest

from db import models as m
from db import enrollment, questionnaires, study_links, study_sessions
from db.models import utcnow
from db.session import init_db, session_scope
from study.app import auth, context, dev, pages_fixed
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
    auth.BAD_TOKENS.reset(); auth.BAD_STUDY_LINKS.reset(); auth.JOINS.reset()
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


def _texts(at: AppTest) -> str:
    parts = [e.value for kind in ("title", "subheader", "markdown", "error", "success", "info", "warning", "caption")
             for e in getattr(at, kind)]
    return "\n".join(str(p) for p in parts)


def _observer(engine, token: str, study: str) -> SessionEngine:
    res = fake_robot_resources() if study == "robot" else fake_driving_resources()
    return SessionEngine.open(engine, token, resources=res)


def test_server_shown_at_is_when_the_next_square_was_drawn(app_env, monkeypatch) -> None:
    # main stamped the page after a click when the *next* click arrived: shown_at 6-30 ms before acted_at
    t0 = dt.datetime(2026, 6, 1, 9, 0, tzinfo=dt.timezone.utc)
    clock = [t0]
    monkeypatch.setattr(context, "now", lambda: clock[0])
    reg = enrollment.register_participant(app_env, "S01", "driving", now=utcnow())  # first enrollment: the square first
    obs = _observer(app_env, reg.token, "driving")
    obs.accept_consent(); obs.finish_instructions()
    at = _app(reg.token)
    t = obs.step().target
    assert t.interface == "square"
    clock[0] = t0 + dt.timedelta(seconds=4)
    at.session_state[f"sq-{t.target_id}-0-inject"] = (0.95, -0.95)  # the first click, 4 s after the page
    at.run()
    clock[0] = t0 + dt.timedelta(seconds=11)
    at.session_state[f"sq-{t.target_id}-1-inject"] = (0.9, -0.9)  # the second, 7 s after its page was drawn
    at.run()
    assert not at.exception
    with session_scope(app_env, read_only=True) as s:
        rows = s.execute(select(m.Attempt.number, m.Attempt.shown_at, m.Attempt.acted_at)
                         .order_by(m.Attempt.number)).all()
    stamps = [(n, shown.replace(tzinfo=dt.timezone.utc), acted.replace(tzinfo=dt.timezone.utc)) for n, shown, acted in rows]
    assert stamps == [(1, t0, t0 + dt.timedelta(seconds=4)),
                      (2, t0 + dt.timedelta(seconds=4), t0 + dt.timedelta(seconds=11))]


def _to_questionnaire(obs: SessionEngine):
    while (step := obs.step()).kind != "questionnaire":
        t = step.target
        obs.slider(1.0, t.task, False, action_key=f"x{t.target_id}-{t.real_attempts}", target_id=t.target_id)
    return step


def test_missing_answers_are_marked_not_only_counted(app_env) -> None:
    reg = enrollment.register_participant(app_env, "S02", "robot", now=utcnow())
    obs = _observer(app_env, reg.token, "robot")
    obs.accept_consent(); obs.finish_instructions()
    step = _to_questionnaire(obs)
    at = _app(reg.token)
    while go := [b for b in at.button if b.key and b.key.startswith("ended_go_")]:
        go[0].click().run()
    skip = {2, 7}  # statements left out (1-based)
    for number, (item, _, _) in enumerate(step.items, start=1):
        if number not in skip:
            at.radio(key=f"q-{step.method}-{item}").set_value(5)
    next(b for b in at.button if b.label == "Submit").click().run()
    marks = [md.value for md in at.markdown if "is not answered yet" in md.value]
    assert marks == [":red[**Statement 2 is not answered yet.**]", ":red[**Statement 7 is not answered yet.**]"]
    assert any("2 of 20 are not answered yet (statements 2, 7, marked in red above)" in e.value for e in at.error)
    assert at.radio(key=f"q-{step.method}-{step.items[1][0]}").label.startswith("2. ")
    at.radio(key=f"q-{step.method}-{step.items[1][0]}").set_value(3).run()  # answered: its mark goes
    assert [md.value for md in at.markdown if "is not answered yet" in md.value] == [
        ":red[**Statement 7 is not answered yet.**]"]


@pytest.mark.parametrize("online", [False, True])
def test_the_withdrawn_page_speaks_to_online_participants(app_env, online) -> None:
    if online:
        link = study_links.open_study_link(app_env, "driving", now=utcnow())
        reg = study_links.join_study(app_env, "driving", link.join_key, now=utcnow())
    else:
        reg = enrollment.register_participant(app_env, "S03", "driving", now=utcnow())
    code = study_sessions.session_progress(app_env, "driving")[0].code
    enrollment.withdraw_participant(app_env, code, now=utcnow())
    at = _app(reg.token)
    text = _texts(at)
    assert [t.value for t in at.title] == ["Session ended"]
    if online:  # main: "Please speak to the experimenter." to someone at home
        assert pages_fixed.WITHDRAWN_LAB not in text and "write to the investigator" in text
        assert "**Investigator:**" in text and code in text
    else:
        assert pages_fixed.WITHDRAWN_LAB in text


def test_a_second_views_final_answers_get_the_notice(app_env) -> None:
    reg = enrollment.register_participant(app_env, "S04", "robot", now=utcnow())
    obs = _observer(app_env, reg.token, "robot")
    obs.accept_consent(); obs.finish_instructions()
    for _ in range(100):
        step = obs.step()
        if step.kind == "final":
            break
        if step.kind == "questionnaire":
            obs.submit_questionnaire(step.method, {i: 4 for i, _, _ in step.items}, {})
        else:
            t = step.target
            obs.slider(1.0, t.task, False, action_key=f"x{t.target_id}-{t.real_attempts}", target_id=t.target_id)
    at = _app(reg.token)
    while go := [b for b in at.button if b.key and b.key.startswith("ended_go_")]:
        go[0].click().run()
    assert "Last questions" in _texts(at)
    obs.submit_final(step.choices[0], "from the other window")  # another view finishes first
    at.radio(key="final_pref").set_value(step.labels[1])
    at.text_area(key="final_comments").input("from this window")
    next(b for b in at.button if b.label == "Finish").click().run()
    text = _texts(at)
    assert "Thank you!" in text and "already answered" in text  # main: "Thank you!" and nothing said
    _, stored = questionnaires.questionnaire_answers(app_env, obs.session_id, "final")
    assert stored["comments"] == "from the other window"
