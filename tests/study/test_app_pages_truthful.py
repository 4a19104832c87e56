"""Pages that cannot lie (issue 33 item 5), in Streamlit's AppTest with the tests' fake models: the
server's shown_at is when the page was shown, missing questionnaire answers are marked, the
withdrawn page speaks to online participants, a second view's final answers get the notice."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import pytest
from sqlalchemy import select
from streamlit.testing.v1 import AppTest

from db import enrollment as en
from db import models as m
from db import repository as repo
from db.models import utcnow
from db.session import init_db, session_scope
from study.app import auth, context, dev, pages_fixed
from study.engine import SessionEngine
from study.protocols import load_protocol
from study_fakes import FAKES_APP, fake_driving_resources, fake_robot_resources

MAIN = str(Path(__file__).resolve().parents[2] / "study" / "app" / "main.py")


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
        repo.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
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

def test_a_second_views_final_answers_get_the_notice(app_env) -> None:
    reg = repo.register_participant(app_env, "S04", "robot", now=utcnow())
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
    _, stored = repo.questionnaire_answers(app_env, obs.session_id, "final")
    assert stored["comments"] == "from the other window"
