"""Streamlit AppTest of every page and a complete session of each protocol (fake models).

Square clicks can't be driven in AppTest (a browser component), so they are injected through
session state under "sq-<target>-<n>-inject", the path the page reads when the square sent nothing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import func, select
from streamlit.testing.v1 import AppTest

from db import models as m
from db import enrollment
from db.models import utcnow
from db.session import init_db, session_scope
from study import models
from study.app import dev
from study.engine import SessionEngine
from study.protocols import load_protocol
from study_fakes import FAKES_APP, fake_driving_resources, fake_robot_resources

MAIN = str(Path(__file__).resolve().parents[3] / "study" / "app" / "main.py")


@pytest.fixture()
def app_env(tmp_path: Path, monkeypatch):
    url = f"sqlite:///{tmp_path / 'app.sqlite'}"
    monkeypatch.setenv("PECAN_STUDY_DB_URL", url)
    monkeypatch.setenv(dev.ENV, FAKES_APP)  # the app's dry-run switch serves the test fakes
    monkeypatch.setenv("PECAN_STUDY_ADMIN_PASSWORD", "secret-pw-0123")
    monkeypatch.setenv("PECAN_STUDY_ADMIN_HASH_FILE", str(tmp_path / "admin.hash"))
    dev.clear_cache()
    engine = init_db(url)
    for sid in ("robot", "driving", "followup"):
        p = load_protocol(sid)
        enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    yield engine
    dev.clear_cache()
    engine.dispose()


def _app(token: str | None = None, past_ended: bool = True) -> AppTest:
    """The app for `token`; with `past_ended`, Continue on the result pages of targets a test
    ended from outside the app (they wait for Continue, restored from the database)."""
    at = AppTest.from_file(MAIN, default_timeout=60)
    if token:
        at.query_params["token"] = token
    at.run()
    while past_ended and (go := [b for b in at.button if b.key and b.key.startswith("ended_go_")]):
        go[0].click().run()
    return at


def _texts(at: AppTest) -> str:
    parts = [e.value for kind in ("title", "subheader", "markdown", "error", "success", "info", "warning", "caption")
             for e in getattr(at, kind)]
    return "\n".join(str(p) for p in parts)


def _observer(engine, token: str, study: str) -> SessionEngine:
    res = fake_robot_resources() if study == "robot" else fake_driving_resources()
    return SessionEngine.open(engine, token, resources=res)


def _button(at: AppTest, label: str):
    return next(b for b in at.button if b.label == label)


def _drive(at: AppTest, obs: SessionEngine, max_runs: int = 300) -> list[str]:
    """Act like a participant on each page until the thank-you page; returns the step ids seen."""
    seen = []
    for _ in range(max_runs):
        assert not at.exception, at.exception
        if "ended" in at.session_state:  # the result page after a target ended
            assert "Target reached" in _texts(at) or "No attempts left" in _texts(at)
            next(b for b in at.button if b.key and b.key.startswith("ended_go")).click().run()
            continue
        step = obs.step()
        seen.append(step.id)
        if step.kind == "consent":
            assert "Welcome" in _texts(at)
            at.checkbox(key="consent_box").check().run()
            at.button(key="consent_go").click().run()
        elif step.kind == "instructions":
            at.button(key="instructions_go").click().run()
        elif step.kind == "target":
            t = step.target
            n = len(t.history)
            if t.block_kind == "practice":  # the experimenter skips it from the console
                obs.skip_practice()
                at.run()
                continue
            assert f"target {t.index + 1} of" in _texts(at)
            if t.interface == "square":
                z = ((t.style[0] - 71.5) / 30.0, (t.style[1] - 20.0) / 10.0) if n else (0.95, -0.95)
                at.session_state[f"sq-{t.target_id}-{n}-inject"] = z
                at.run()
            elif t.interface == "slider":
                v = (t.style[0] - 20.5 - (2.0 if step.method == "segma" else 0.0)) / 15.0
                at.slider(key=f"slider-{t.target_id}").set_value(round(max(-1, min(1, v if n else -v)), 2))
                at.button(key=f"ex-{t.target_id}-{n}").click().run()
            else:
                at.button(key=f"pref-{t.target_id}-{n}-A").click().run()
        elif step.kind == "questionnaire":
            for item, _, _ in step.items:
                at.radio(key=f"q-{step.method}-{item}").set_value(5)
            _button(at, "Submit").click().run()
        elif step.kind == "final":
            at.radio(key="final_pref").set_value(step.labels[0])
            at.text_area(key="final_comments").input("all good")
            _button(at, "Finish").click().run()
        elif step.kind == "done":
            assert "Thank you" in _texts(at)
            return seen
    raise AssertionError(f"no end: {seen[-5:]}")


def _count(engine, model, *where) -> int:
    with session_scope(engine, read_only=True) as s:
        return s.scalar(select(func.count()).select_from(model).where(*where))


@pytest.mark.parametrize("study", ["robot", "driving"])
def test_complete_session_in_the_app(app_env, study) -> None:
    reg = enrollment.register_participant(app_env, "A01", study, now=utcnow())
    at = _app(reg.token)
    seen = _drive(at, _observer(app_env, reg.token, study))
    assert seen[0] == "consent" and "final" in seen
    p = load_protocol(study)
    with session_scope(app_env, read_only=True) as s:
        targets = s.scalars(select(m.Target)).all()
        assert len(targets) == 2 * p.n_targets and all(t.status != "open" for t in targets)
        assert all(a.decision_time_ms is not None for t in targets for a in t.attempts)
    assert _count(app_env, m.QuestionnaireAnswer) > 0
    assert _count(app_env, m.Event, m.Event.kind == "page_shown") >= len(set(seen))


@pytest.mark.slow
def test_complete_followup_session_in_the_app(app_env) -> None:
    reg = enrollment.register_participant(app_env, "A02", "followup", now=utcnow())
    at = _app(reg.token)
    seen = _drive(at, _observer(app_env, reg.token, "followup"), max_runs=400)
    assert "final" in seen and ("aprel/practice/0" in seen or "pecan/practice/0" in seen)
    with session_scope(app_env, read_only=True) as s:
        statuses = s.scalars(select(m.Target.status).join(m.Block).where(m.Block.kind == "test")).all()
    assert len(statuses) == 8 and "open" not in statuses


def test_practice_page_shows_timer_and_console_skip(app_env) -> None:
    reg = enrollment.register_participant(app_env, "A03", "followup", now=utcnow())
    obs = _observer(app_env, reg.token, "followup")
    obs.accept_consent(); obs.finish_instructions()
    at = _app(reg.token)
    assert "practice" in _texts(at)
    assert any("Practice time left" in (p.text or "") for p in at.get("progress")) or at.get("progress")
    obs.skip_practice()
    at.run()
    assert "target 1 of 4" in _texts(at)


def test_double_click_on_execute_records_one_attempt(app_env) -> None:
    reg = enrollment.register_participant(app_env, "A04", "robot", now=utcnow())
    obs = _observer(app_env, reg.token, "robot")
    obs.accept_consent(); obs.finish_instructions()
    at = _app(reg.token)
    t = obs.step().target
    # the same rendered button fires twice (double click): the action key is bound at render time
    btn = at.button(key=f"ex-{t.target_id}-0")
    btn.click().run()
    assert _count(app_env, m.Attempt) == 1
    eng = at.session_state["engine"]
    eng.slider(0.0, t.task, False, action_key=f"s{eng.session_id}:t{t.target_id}:n0:execute")
    assert _count(app_env, m.Attempt) == 1
    assert "closest to you" in _texts(at) and "(target " in _texts(at)


def test_a_stale_tab_is_refused_and_shows_the_current_step(app_env) -> None:
    """Issue 19 D1: this tab still shows target 1 when another window finishes it; its Execute is
    refused with "continues in another window", nothing recorded, and the tab moves on."""
    reg = enrollment.register_participant(app_env, "A14", "robot", now=utcnow())
    obs = _observer(app_env, reg.token, "robot")
    obs.accept_consent(); obs.finish_instructions()
    at = _app(reg.token)
    step = obs.step()
    t = step.target
    v = (t.style[0] - 20.5 - (2.0 if step.method == "segma" else 0.0)) / 15.0
    assert obs.slider(v, t.task, False, action_key="other-window", target_id=t.target_id).target_status == "succeeded"
    at.button(key=f"ex-{t.target_id}-0").click().run()
    assert "continues there" in "\n".join(w.value for w in at.warning)
    assert _count(app_env, m.Attempt) == 1  # only the other window's
    # the current step is the other window's "Target reached!" page (kept until Continue, issue 17),
    # then the next target's page
    assert "Target reached!" in [x.value for x in at.title]
    at.button(key=[b.key for b in at.button if b.key.startswith("ended_go_")][0]).click().run()
    assert f"ex-{obs.step().target.target_id}-0" in [b.key for b in at.button]


def test_pour_coffee_preview_disabled(app_env) -> None:
    reg = enrollment.register_participant(app_env, "A05", "robot", now=utcnow())
    obs = _observer(app_env, reg.token, "robot")
    obs.accept_consent(); obs.finish_instructions()
    while obs.step().target.task != "pour_coffee":
        t = obs.step().target
        obs.slider(1.0, t.task, False, action_key=f"x{t.target_id}{t.real_attempts}")
    at = _app(reg.token)
    t = obs.step().target
    assert at.button(key=f"pv-{t.target_id}-0").disabled
    assert not at.button(key=f"ex-{t.target_id}-0").disabled


def test_bad_token_shows_message_and_logs(app_env) -> None:
    from study.app import auth

    auth.BAD_TOKENS.reset()
    at = _app("nonsense-token")
    assert not at.exception
    assert any("not valid" in e.value for e in at.error)
    # counted, not one row per visit: logged in aggregate (tests/reliability/test_reliability_console.py)
    assert _count(app_env, m.Event, m.Event.kind == "error") == 0


def test_model_failure_shows_message(app_env, monkeypatch) -> None:
    monkeypatch.delenv(dev.ENV)  # the real models, from an empty models folder
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", "/nonexistent/models")
    reg = enrollment.register_participant(app_env, "A06", "robot", now=utcnow())
    obs = _observer(app_env, reg.token, "robot")
    obs.accept_consent(); obs.finish_instructions()
    at = _app(reg.token)
    assert any("could not be loaded" in e.value and "not prepared" in e.value for e in at.error)
    assert obs.step().id == "pecan/test/0" or obs.step().id == "segma/test/0"


def test_console_password_register_withdraw_delete(app_env) -> None:
    at = _app()
    assert "Experimenter console" in _texts(at) and not at.tabs
    at.text_input(key="admin_pw").input("wrong")
    _button(at, "Log in").click().run()
    assert any("Wrong password" in e.value for e in at.error)
    at.text_input(key="admin_pw").input("secret-pw-0123")
    _button(at, "Log in").click().run()
    assert len(at.tabs) == 3
    at.selectbox(key="study").set_value("robot").run()
    at.text_input(key="new_code").input("C01")
    _button(at, "Register").click().run()
    assert any("Registered C01" in s.value for s in at.success)
    assert "?token=" in "".join(c.value for c in at.code)
    at.button(key="wd-C01").click().run()
    with session_scope(app_env, read_only=True) as s:
        assert s.scalar(select(m.Participant.withdrawn).where(m.Participant.code == "C01"))
    at.checkbox(key="delc-C01").check().run()
    at.button(key="del-C01").click().run()
    assert _count(app_env, m.Participant, m.Participant.code == "C01") == 0
    at.button(key="export").click().run()
    assert not at.exception and "export_zip" in at.session_state


def test_withdrawn_participant_sees_ended_page(app_env) -> None:
    reg = enrollment.register_participant(app_env, "A07", "driving", now=utcnow())
    at = _app(reg.token)
    enrollment.withdraw_participant(app_env, "A07", now=utcnow())
    at.run()
    assert "Session ended" in _texts(at) and not at.button


def test_rendering_failure_is_shown_and_logged(app_env) -> None:
    reg = enrollment.register_participant(app_env, "A08", "driving", now=utcnow())
    obs = _observer(app_env, reg.token, "driving")
    obs.accept_consent(); obs.finish_instructions()
    res = dev.resources_for(load_protocol("driving"), "A08")  # the app's (fake) resources

    def broken(states, task, dt):
        raise ValueError("a step faster than 200 km/h")

    res.render = broken
    at = _app(reg.token)
    assert any("could not be shown" in w.value and "200 km/h" in w.value for w in at.warning)
    with session_scope(app_env, read_only=True) as s:
        kinds = [(e.payload or {}).get("reason") for e in s.scalars(select(m.Event).where(m.Event.kind == "error"))]
    assert "render" in kinds and obs.step().id.endswith("/test/0")


def test_click_result_and_counter_in_the_same_run(app_env) -> None:
    reg = enrollment.register_participant(app_env, "A09", "driving", now=utcnow())  # first enrollment: PECAN first
    obs = _observer(app_env, reg.token, "driving")
    obs.accept_consent(); obs.finish_instructions()
    at = _app(reg.token)
    assert "What the corners of the square do" in _texts(at)
    t = obs.step().target
    at.session_state[f"sq-{t.target_id}-0-inject"] = (-1.0, -1.0)
    at.run()
    text = _texts(at)
    assert "Attempts used: 1 of 30" in text and "Your click 1" in text
    # per task and dimension: the measured value, the target and the mark of the unrounded check
    from study.app.results import mark
    from study.engine.scoring import dimension_checks

    (a,) = obs.step().target.history
    for o in a.outcomes:
        checks = dimension_checks(o.style, t.style, t.tolerance)
        line = next(x for x in text.splitlines() if x.startswith(obs.domain.task_name(o.task) + ": max speed"))
        assert f"(target {t.style[0]:.0f} ± {t.tolerance[0]:g}) {mark(checks[0])}" in line
        assert line.endswith(f"(target {t.style[1]:.0f} ± {t.tolerance[1]:g}) {mark(checks[1])}")
    assert _count(app_env, m.Attempt) == 1
    at.run()  # a rerun (e.g. the browser reconnecting) does not record the click again
    assert _count(app_env, m.Attempt) == 1


def test_console_skips_practice_and_builds_report(app_env) -> None:
    reg = enrollment.register_participant(app_env, "C02", "followup", now=utcnow())
    obs = _observer(app_env, reg.token, "followup")
    obs.accept_consent(); obs.finish_instructions()
    assert obs.step().target.block_kind == "practice"
    at = _app()
    at.text_input(key="admin_pw").input("secret-pw-0123")
    _button(at, "Log in").click().run()
    at.selectbox(key="study").set_value("followup").run()
    at.selectbox(key="pick").set_value("C02").run()
    at.button(key="skip-C02").click().run()
    assert any("Practice skipped" in s.value for s in at.success)
    assert obs.step().target.block_kind == "test"
    at.button(key="report").click().run()
    assert not at.exception
    assert "report_html" in at.session_state and b"<html" in at.session_state["report_html"][1].lower()


def test_console_prepares_robot_models_with_progress(app_env, monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path / "models"))
    calls = []

    def fake_prepare(code, progress=None, **kw):
        for frac in (0.0, 0.5, 1.0):
            progress(frac, f"training {frac:.0%}")
        calls.append(code)
        return {}

    monkeypatch.setattr(models, "prepare_robot_models", fake_prepare)
    enrollment.register_participant(app_env, "C03", "robot", now=utcnow())
    at = _app()
    at.text_input(key="admin_pw").input("secret-pw-0123")
    _button(at, "Log in").click().run()
    at.selectbox(key="study").set_value("robot").run()
    at.selectbox(key="pick").set_value("C03").run()
    assert "Models: **not prepared**" in _texts(at)
    at.button(key="prep-C03").click().run()
    assert calls == ["C03"] and any("Models ready" in s.value for s in at.success)
    assert _count(app_env, m.Event, m.Event.kind == "models_prepared") == 1


def test_console_shows_the_decoded_quality_and_warns_below_the_floors(app_env, monkeypatch, tmp_path) -> None:
    import json

    from pecan.decoded import decoded_metrics_from_styles, latent_grid
    from study.models.quality import quality_summary

    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path / "models"))
    d = tmp_path / "models" / "robot" / "C04"
    d.mkdir(parents=True)
    grid = latent_grid(1, 17)
    good_styles = np.repeat((30 + 10 * grid)[:, None, :], 3, axis=1)  # the same cm in every task
    bad_styles = good_styles + np.array([0.0, 6.0, -6.0])[None, :, None]  # 6 cm apart across tasks
    good = quality_summary(decoded_metrics_from_styles(grid, good_styles, [20.0], [40.0], [2.0]))
    bad = quality_summary(decoded_metrics_from_styles(grid, bad_styles, [20.0], [40.0], [2.0]))
    for name in ("pecan", "segma"):
        (d / f"{name}.pt").write_bytes(b"x")
    (d / "meta.json").write_text(json.dumps({"decoded_quality": {"pecan": good, "segma": bad}}))
    enrollment.register_participant(app_env, "C04", "robot", now=utcnow())
    at = _app()
    at.text_input(key="admin_pw").input("secret-pw-0123")
    _button(at, "Log in").click().run()
    at.selectbox(key="study").set_value("robot").run()
    at.selectbox(key="pick").set_value("C04").run()
    text = _texts(at)
    assert "Models: **ready**" in text
    assert "pecan: 100% of the interface's points give the same style in every task" in text
    warnings = [w.value for w in at.warning]
    assert any(w.startswith("segma: only 0% of the interface's points") for w in warnings)
    assert not any(w.startswith("pecan:") for w in warnings)


def test_history_lists_answers_in_the_participants_terms(app_env) -> None:
    from study.app.page_queries import answer_text

    enrollment.register_participant(app_env, "Q00", "driving", now=utcnow())  # order 0: PECAN first
    reg = enrollment.register_participant(app_env, "Q01", "driving", now=utcnow())  # order 1: APReL first
    obs = _observer(app_env, reg.token, "driving")
    obs.accept_consent(); obs.finish_instructions()
    assert obs.step().target.interface == "queries"
    at = _app(reg.token)
    t = obs.step().target
    q = obs.next_query()
    at.button(key=f"pref-{t.target_id}-0-B").click().run()
    assert not at.exception
    text = _texts(at)
    assert "Your previous answers" in text and "preferred A" not in text and "preferred B" not in text
    assert f"1. {answer_text(obs.domain, q.style_a, q.style_b, 1)}" in text
    assert f"over A ({obs.domain.format_style(q.style_a)})" in text


def _console(study: str, code: str) -> AppTest:
    at = _app()
    at.text_input(key="admin_pw").input("secret-pw-0123")
    _button(at, "Log in").click().run()
    at.selectbox(key="study").set_value(study).run()
    at.selectbox(key="pick").set_value(code).run()
    return at


@pytest.mark.parametrize("study", ["robot", "driving"])
def test_console_offers_no_skip_practice_without_practice(app_env, study) -> None:
    assert load_protocol(study).practice is None
    enrollment.register_participant(app_env, "K01", study, now=utcnow())
    at = _console(study, "K01")
    assert not at.exception
    assert not any(b.key == "skip-K01" for b in at.button)
    assert "No practice in this protocol." in _texts(at)


def test_console_skip_practice_only_during_practice(app_env) -> None:
    reg = enrollment.register_participant(app_env, "K02", "followup", now=utcnow())
    obs = _observer(app_env, reg.token, "followup")
    obs.accept_consent()
    obs.step()  # the instructions: the console's step column
    at = _console("followup", "K02")
    assert at.button(key="skip-K02").disabled
    obs.finish_instructions()
    assert obs.step().target.block_kind == "practice"
    at.run()
    assert not at.button(key="skip-K02").disabled


def test_robot_console_says_where_the_demonstrations_come_from(app_env) -> None:
    enrollment.register_participant(app_env, "K03", "robot", now=utcnow())
    text = _texts(_console("robot", "K03"))
    assert "no demonstration step" in text and "built-in demonstrator" in text
    assert "after their Pour Coffee demonstrations" not in text


def _robot_at_target(app_env, code: str, task: str | None = None) -> tuple[SessionEngine, AppTest]:
    reg = enrollment.register_participant(app_env, code, "robot", now=utcnow())
    obs = _observer(app_env, reg.token, "robot")
    obs.accept_consent(); obs.finish_instructions()
    while task is not None and obs.step().target.task != task:
        t = obs.step().target
        obs.slider(1.0, t.task, False, action_key=f"x{t.target_id}{t.real_attempts}")
    return obs, _app(reg.token)


def test_slider_ends_are_labelled_closest_and_farthest_with_cm(app_env) -> None:
    _, at = _robot_at_target(app_env, "R01")
    # the fakes decode v to 20 + 15 v cm (PECAN first for the first enrollment): -1 → 5 cm, +1 → 35 cm
    assert any(c.value == "← closest to you (5.0 cm)" for c in at.caption)
    assert "farthest from you (35.0 cm) →" in _texts(at)


def test_pour_coffee_preview_says_why_it_is_off(app_env) -> None:
    obs, at = _robot_at_target(app_env, "R02", "pour_coffee")
    t = obs.step().target
    assert at.button(key=f"pv-{t.target_id}-0").disabled
    assert any(c.value.startswith("No preview in Pour coffee: ") for c in at.caption)


def test_execution_names_the_simulated_robot_and_shows_contacts_with_the_user(app_env) -> None:
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class Touching:
        executed_path: np.ndarray
        style_cm: float
        task_error_cm: float
        contact_details: tuple[str, ...] = ("the carried plate touched the user at waypoint 7.3",
                                            "link2 touched the table at waypoint 1.0")

    res = dev.resources_for(load_protocol("robot"), "R03")  # the app's (fake) resources
    res.backend.execute = lambda path, task: Touching(np.asarray(path), float(path[0, 0]) + 0.5, 1.0)
    obs, at = _robot_at_target(app_env, "R03")
    t = obs.step().target
    at.button(key=f"ex-{t.target_id}-0").click().run()
    assert not at.exception
    assert any(w.value == "**Contact with you** during this motion: the carried plate touched the user at "
               "waypoint 7.3." for w in at.warning)
    assert any("link2 touched the table" in c.value for c in at.caption)
    assert _image_captions(at) == ["Executed on the simulated robot"]
    res.backend.is_real_robot = True  # a driver of a real arm says so
    at.run()
    assert _image_captions(at) == ["Executed on the robot"]


def _image_captions(at: AppTest) -> list[str]:
    """The captions of every image on the page (AppTest has no accessor for them)."""
    out, stack = [], [at.main]
    while stack:
        node = stack.pop()
        if type(node).__name__ == "Image":
            out += [i.caption for i in node.proto.imgs]
        stack.extend(getattr(node, "children", {}).values())
    return out
