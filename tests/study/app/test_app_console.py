"""Issue 17 (console and protocol data), in Streamlit's AppTest with the tests' fake models:
consent text and decline from the protocol, debrief and completion code, a console whose state is
current after every action, reinstate, per-study export, the anonymous study link, bad links."""

from __future__ import annotations

import io
import shutil
import zipfile
from pathlib import Path

import pytest
import yaml
from sqlalchemy import func, select
from streamlit.testing.v1 import AppTest

from db import models as m
from db import enrollment, errors, event_log, questionnaires, study_links, study_sessions
from db.models import utcnow
from db.session import init_db, session_scope
from study import models, protocols
from study.app import auth, console_session, dev
from study.engine import SessionEngine
from study.protocols import load_protocol
from study_fakes import FAKES_APP, fake_driving_resources, fake_robot_resources

MAIN = str(Path(__file__).resolve().parents[3] / "study" / "app" / "main.py")
PW = "secret-pw-0123"


@pytest.fixture()
def app_env(tmp_path: Path, monkeypatch):
    url = f"sqlite:///{tmp_path / 'app.sqlite'}"
    monkeypatch.setenv("PECAN_STUDY_DB_URL", url)
    monkeypatch.setenv(dev.ENV, FAKES_APP)
    monkeypatch.setenv("PECAN_STUDY_ADMIN_PASSWORD", PW)
    monkeypatch.setenv("PECAN_STUDY_ADMIN_HASH_FILE", str(tmp_path / "admin.hash"))
    monkeypatch.setenv(console_session.ENV_KEY_FILE, str(tmp_path / "session.key"))
    dev.clear_cache()
    auth.BAD_TOKENS.reset(); auth.BAD_STUDY_LINKS.reset(); auth.JOINS.reset()
    engine = init_db(url)
    for sid in ("robot", "driving", "followup"):
        p = load_protocol(sid)
        enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    yield engine
    dev.clear_cache()
    engine.dispose()


def _app(**params: str) -> AppTest:
    at = AppTest.from_file(MAIN, default_timeout=60)
    for k, v in params.items():
        at.query_params[k] = v
    return at.run()


def _past_ended(at: AppTest) -> AppTest:
    """Continue on the result pages of targets ended from outside the app (they wait for it)."""
    while go := [b for b in at.button if b.key and b.key.startswith("ended_go_")]:
        go[0].click().run()
    return at


def _texts(at: AppTest) -> str:
    parts = [e.value for kind in ("title", "subheader", "markdown", "error", "success", "info", "warning", "caption",
                                  "code")
             for e in getattr(at, kind)]
    return "\n".join(str(p) for p in parts)


def _count(engine, model, *where) -> int:
    with session_scope(engine, read_only=True) as s:
        return s.scalar(select(func.count()).select_from(model).where(*where))


def _rows(engine) -> dict[str, int]:
    """Row counts of every table: 'no data written' compares two of these."""
    return {t.name: _count(engine, t) for t in m.Base.metadata.sorted_tables}


def _status(engine, code: str) -> str:
    with session_scope(engine, read_only=True) as s:
        return s.scalar(select(m.Session.status).join(m.Participant).where(m.Participant.code == code))


def _console(study: str, code: str | None = None) -> AppTest:
    at = _app()
    at.text_input(key="admin_pw").input(PW)
    next(b for b in at.button if b.label == "Log in").click().run()
    at.selectbox(key="study").set_value(study).run()
    if code is not None:
        at.selectbox(key="pick").set_value(code).run()
    return at


# ------------------------------------------------------------------ consent, decline, debrief


def test_consent_page_shows_the_protocols_text_and_contacts(app_env) -> None:
    reg = enrollment.register_participant(app_env, "P01", "robot", now=utcnow())
    at = _app(token=reg.token)
    texts = load_protocol("robot").texts
    shown = _texts(at)
    assert texts.consent in shown and "**Investigator:**" in shown and "approval number" in shown
    assert "You are invited to take part in a study about teaching robots how to behave" not in shown  # the old paragraph
    assert at.button(key="consent_decline").label == "I do not consent"


def test_decline_is_one_event_status_declined_and_nothing_more(app_env) -> None:
    reg = enrollment.register_participant(app_env, "P02", "driving", now=utcnow())
    at = _app(token=reg.token)
    before = _rows(app_env)
    at.button(key="consent_decline").click().run()
    assert _status(app_env, "P02") == "declined"
    assert "You chose not to take part" in _texts(at) and not at.button
    after = _rows(app_env)
    assert after["events"] == before["events"] + 1  # the decline itself; no page_shown afterwards
    assert _count(app_env, m.Event, m.Event.kind == enrollment.DECLINE_EVENT) == 1
    at.session_state["engine"].decline_consent()  # a second click that reached the server: still one
    at.run(); _app(token=reg.token)  # a reload and a new tab: the decline page, nothing written
    assert _rows(app_env) == after
    with session_scope(app_env, read_only=True) as s:
        assert s.scalar(select(m.Session.current_step)) == "consent"
    assert _count(app_env, m.Block) == 0


def _protocols_with(tmp_path: Path, monkeypatch, study: str, **edit) -> None:
    """Serve the protocols from a copy in which `study`'s file has these top-level fields."""
    folder = tmp_path / "protocols"
    shutil.copytree(protocols.PROTOCOL_DIR, folder, ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    data = yaml.safe_load((folder / f"{study}.yaml").read_text())
    data.update(edit)
    (folder / f"{study}.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    monkeypatch.setattr(protocols, "PROTOCOL_DIR", folder)


def test_last_page_shows_debrief_contacts_code_and_the_panel_button(app_env, tmp_path, monkeypatch) -> None:
    url = "https://app.prolific.com/submissions/complete?cc=C1A2B3"
    _protocols_with(tmp_path, monkeypatch, "driving", completion={"code": "C1A2B3", "redirect_url": url})
    reg = enrollment.register_participant(app_env, "P03", "driving", now=utcnow())
    study_sessions.record_consent(app_env, reg.session_id, now=utcnow())
    questionnaires.complete_session(app_env, reg.session_id, {}, now=utcnow())
    at = _app(token=reg.token)
    text = _texts(at)
    assert "Thank you!" in text and load_protocol("driving").texts.debrief in text
    assert "**Ethics board:**" in text and "P03" in text
    assert "C1A2B3" in [c.value for c in at.code]
    (button,) = at.get("link_button")
    assert button.proto.url == url and button.proto.label == "Return to the panel"


def test_last_page_without_completion_says_close_the_page(app_env) -> None:
    reg = enrollment.register_participant(app_env, "P04", "robot", now=utcnow())
    study_sessions.record_consent(app_env, reg.session_id, now=utcnow())
    questionnaires.complete_session(app_env, reg.session_id, {}, now=utcnow())
    at = _app(token=reg.token)
    assert "You can close this page." in _texts(at) and not at.get("link_button") and not at.code


# ------------------------------------------------------------------ bad links: one page, no data


@pytest.mark.parametrize("case", ["unknown", "withdrawn", "deleted"])
def test_a_bad_token_gets_one_clear_page_and_no_data(app_env, case) -> None:
    reg = enrollment.register_participant(app_env, "P05", "driving", now=utcnow())
    token = "no-such-token" if case == "unknown" else reg.token
    if case == "withdrawn":
        enrollment.withdraw_participant(app_env, "P05", now=utcnow())
    if case == "deleted":
        enrollment.delete_participant(app_env, "P05", now=utcnow())
    before = _rows(app_env)
    at = _app(token=token)
    assert not at.exception and not at.button
    if case == "withdrawn":
        assert [t.value for t in at.title] == ["Session ended"]
    else:
        assert [e.value for e in at.error] == [auth.INVALID_LINK]
    at.run()
    assert _rows(app_env) == before


def test_deleted_while_the_page_is_open_shows_the_bad_link_page(app_env) -> None:
    reg = enrollment.register_participant(app_env, "P06", "driving", now=utcnow())
    at = _app(token=reg.token)
    assert "Welcome" in _texts(at)
    enrollment.delete_participant(app_env, "P06", now=utcnow())
    at.run()
    assert not at.exception and [e.value for e in at.error] == [auth.INVALID_LINK]
    assert _count(app_env, m.Session) == 0


def test_actions_of_a_page_opened_before_withdrawal_record_nothing(app_env) -> None:
    reg = enrollment.register_participant(app_env, "P07", "robot", now=utcnow())
    obs = SessionEngine.open(app_env, reg.token, resources=fake_robot_resources())
    obs.accept_consent(); obs.finish_instructions()
    at = _app(token=reg.token)
    t = obs.step().target
    execute = at.button(key=f"ex-{t.target_id}-0")
    enrollment.withdraw_participant(app_env, "P07", now=utcnow())
    execute.click().run()
    assert _count(app_env, m.Attempt) == 0 and "Session ended" in _texts(at)


# ------------------------------------------------------------------ console state


def test_console_withdraw_shows_withdrawn_and_reinstate_undoes_it(app_env) -> None:
    reg = enrollment.register_participant(app_env, "C01", "robot", now=utcnow())
    SessionEngine.open(app_env, reg.token, resources=fake_robot_resources()).accept_consent()
    at = _console("robot", "C01")
    assert "status: **in_progress**" in _texts(at)
    at.button(key="wd-C01").click().run()
    text = _texts(at)
    assert "status: **withdrawn**" in text and "in_progress" not in text
    assert not any(b.key == "wd-C01" for b in at.button)
    assert _status(app_env, "C01") == "withdrawn"
    at.button(key="rein-C01").click().run()
    assert "status: **in_progress**" in _texts(at) and _status(app_env, "C01") == "in_progress"
    assert any("reinstated" in s.value for s in at.success)
    assert any(b.key == "wd-C01" for b in at.button)


def test_console_delete_removes_the_panel_link_and_button(app_env) -> None:
    enrollment.register_participant(app_env, "C02", "robot", now=utcnow())
    enrollment.register_participant(app_env, "C03", "robot", now=utcnow())
    at = _console("robot", "C02")
    at.checkbox(key="delc-C02").check().run()
    at.button(key="del-C02").click().run()
    assert not at.exception and any("All data of C02 deleted" in s.value for s in at.success)
    assert not any(b.key and b.key.endswith("-C02") for b in at.button)
    assert "**C02**" not in _texts(at) and "C02" not in at.selectbox(key="pick").options
    assert _count(app_env, m.Participant, m.Participant.code == "C02") == 0


def test_console_after_prepare_says_ready_only(app_env, monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path / "models"))
    prepared = []

    def fake_prepare(code, progress=None, **kw):
        progress(1.0, "done")
        prepared.append(code)

    monkeypatch.setattr(models, "prepare_robot_models", fake_prepare)
    monkeypatch.setattr(models, "robot_models_ready", lambda code: code in prepared)
    enrollment.register_participant(app_env, "C04", "robot", now=utcnow())
    at = _console("robot", "C04")
    assert "Models: **not prepared**" in _texts(at)
    at.button(key="prep-C04").click().run()
    text = _texts(at)
    assert "Models: **ready**" in text and "not prepared" not in text and "Models ready." in text


def test_console_finished_declined_and_real_attempts_without_practice(app_env) -> None:
    done = enrollment.register_participant(app_env, "C05", "followup", now=utcnow())
    study_sessions.record_consent(app_env, done.session_id, now=utcnow())
    study_sessions.set_current_step(app_env, done.session_id, "aprel/practice/0")  # a stale step id
    questionnaires.complete_session(app_env, done.session_id, {}, now=utcnow())
    no = enrollment.register_participant(app_env, "C06", "followup", now=utcnow())
    enrollment.record_decline(app_env, no.session_id, now=utcnow())
    busy = enrollment.register_participant(app_env, "C07", "followup", now=utcnow())
    obs = SessionEngine.open(app_env, busy.token, resources=fake_driving_resources())
    obs.accept_consent(); obs.finish_instructions()
    t = obs.step().target
    assert t.block_kind == "practice"
    for i in range(2):  # two practice actions: not real attempts of the study
        if t.interface == "queries":
            obs.next_query()
            obs.answer_query(0, action_key=f"p{i}", target_id=t.target_id)
        else:
            obs.click((0.1 * i, 0.0), action_key=f"p{i}", target_id=t.target_id)
    assert obs.step().target.block_kind == "practice" and len(obs.step().target.history) == 2
    assert _count(app_env, m.Attempt, m.Attempt.is_real.is_(True)) == 2  # real, but practice
    at = _console("followup", "C05")
    assert "step: finished" in _texts(at) and "aprel/practice/0" not in _texts(at)
    table = at.dataframe[0].value.set_index("code")
    assert table.loc["C05", "step"] == "finished" and table.loc["C06", "step"] == "declined consent"
    assert table.loc["C07", "real attempts (test)"] == 0
    assert table.loc["C06", "status"] == "declined"


def test_console_warns_about_placeholders_in_the_protocol(app_env) -> None:
    at = _console("robot")
    assert any("FILL IN" in w.value and "consent.ethics_board.approval" in w.value for w in at.warning)


# ------------------------------------------------------------------ login kept


def test_console_cookie_round_trip_and_refusals(app_env, monkeypatch) -> None:
    value = console_session.issue(now=1_000_000.0)
    assert console_session.valid(value, now=1_000_000.0 + 3600)
    assert not console_session.valid(value, now=1_000_000.0 + console_session.CONSOLE_SESSION_S + 1)  # expired
    expiry, nonce, sig = value.split(".")
    assert not console_session.valid(f"{int(expiry) + 10**6}.{nonce}.{sig}", now=1_000_000.0)  # longer life: forged
    assert not console_session.valid(f"{expiry}.{'0' * 16}.{sig}", now=1_000_000.0)  # another login's nonce
    assert not console_session.valid("x", now=0) and not console_session.valid(None, now=0)
    monkeypatch.setenv("PECAN_STUDY_ADMIN_PASSWORD", "another-password-456")
    assert not console_session.valid(value, now=1_000_000.0)  # a new password logs every browser out
    assert "Max-Age=0" in console_session.cookie_script(None)
    with pytest.raises(ValueError):
        console_session.cookie_script("a;b")


def test_console_login_asks_the_browser_to_keep_the_cookie(app_env) -> None:
    at = _app()
    at.text_input(key="admin_pw").input(PW)
    next(b for b in at.button if b.label == "Log in").click().run()
    frames = at.get("iframe")
    assert frames and "document.cookie" in frames[0].proto.srcdoc and console_session.COOKIE in frames[0].proto.srcdoc
    next(b for b in at.sidebar.button if b.key == "logout").click().run()
    assert "Password" in [t.label for t in at.text_input]


# ------------------------------------------------------------------ per-study export


def test_console_exports_one_study_or_all(app_env) -> None:
    enrollment.register_participant(app_env, "E01", "robot", now=utcnow())
    enrollment.register_participant(app_env, "E02", "driving", now=utcnow())
    at = _console("robot")
    at.button(key="export").click().run()
    name, data = at.session_state["export_zip"]
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        participants = z.read("participants.csv").decode()
        studies = z.read("studies.csv").decode()
    assert name == "robot" and "E01" in participants and "E02" not in participants
    assert "driving" not in studies
    at.radio(key="data_scope").set_value("every study").run()
    at.button(key="export").click().run()
    with zipfile.ZipFile(io.BytesIO(at.session_state["export_zip"][1])) as z:
        assert "E02" in z.read("participants.csv").decode()


# ------------------------------------------------------------------ anonymous study link


def test_study_link_registers_on_arrival_once_counterbalanced(app_env) -> None:
    link = study_links.open_study_link(app_env, "driving", now=utcnow())
    at = _app(study="driving", join=link.join_key)
    assert not at.exception and "Welcome" in _texts(at)
    token = at.query_params["token"]
    assert "join" not in at.query_params and isinstance(token, str)
    at.run()  # a rerun in the same browser session registers nobody new
    sessions = study_sessions.list_sessions(app_env, "driving")
    assert len(sessions) == 1 and sessions[0].code.startswith("W")
    second = _app(study="driving", join=link.join_key)  # another visitor
    assert second.query_params["token"] != token
    assert [s.order_index for s in study_sessions.list_sessions(app_env, "driving")] == [0, 1]
    at.button(key="consent_decline").click().run()  # the joined participant's page works as any other
    assert sum(s.status == "declined" for s in study_sessions.list_sessions(app_env, "driving")) == 1


def test_closed_and_wrong_study_links_register_nobody(app_env) -> None:
    link = study_links.open_study_link(app_env, "driving", now=utcnow())
    study_links.close_study_link(app_env, "driving", now=utcnow())
    at = _app(study="driving", join=link.join_key)
    assert [t.value for t in at.title] == ["This study is closed"] and not at.button
    bad = _app(study="driving", join="guessed")
    assert [e.value for e in bad.error] == [auth.INVALID_STUDY_LINK]
    assert _count(app_env, m.Session) == 0


def test_bad_study_links_are_rate_limited_and_logged_in_aggregate(app_env) -> None:
    logged = []
    for _ in range(auth.BAD_STUDY_LINKS.per_window):
        out = auth.study_link_visit("driving", "bad", "1.2.3.4", join=lambda: "never",
                                    check=lambda: (_ for _ in ()).throw(errors.BadStudyLink("bad")),
                                    log=lambda *a: logged.append(a))
        assert out.message == auth.INVALID_STUDY_LINK
    checked = []
    out = auth.study_link_visit("driving", "bad", "1.2.3.4", join=lambda: "never",
                                check=lambda: checked.append(1), log=lambda *a: logged.append(a))
    assert "Too many invalid study links" in out.message and not checked  # refused before any lookup
    summary = auth.BAD_STUDY_LINKS.take_summary(force=True)
    assert summary.visits == 11 and summary.refused == 1


def test_registrations_per_client_through_a_link_are_limited(app_env) -> None:
    made = []
    for i in range(auth.JOINS_PER_WINDOW):
        out = auth.study_link_visit("driving", "k", "5.6.7.8", join=lambda: made.append(1) or "tok",
                                    check=lambda: None, log=lambda *a: None)
        assert out.token == "tok"
    out = auth.study_link_visit("driving", "k", "5.6.7.8", join=lambda: made.append(1) or "tok",
                                check=lambda: None, log=lambda *a: None)
    assert out.token is None and "Too many new sessions" in out.message and len(made) == auth.JOINS_PER_WINDOW


def test_console_opens_closes_and_renews_the_study_link(app_env) -> None:
    at = _console("driving")
    at.button(key="link-open").click().run()
    link = study_links.get_study_link(app_env, "driving")
    assert link.open and any(f"join={link.join_key}" in c.value and "study=driving" in c.value for c in at.code)
    at.button(key="link-close").click().run()
    assert not study_links.get_study_link(app_env, "driving").open and "Closed" in _texts(at)
    at.button(key="link-renew").click().run()
    renewed = study_links.get_study_link(app_env, "driving")
    assert renewed.open and renewed.join_key != link.join_key


# ------------------------------------------------------------------ a double submit is recorded once


def test_double_submit_of_a_questionnaire_and_the_final_page_records_once(app_env) -> None:
    reg = enrollment.register_participant(app_env, "S01", "robot", now=utcnow())
    obs = SessionEngine.open(app_env, reg.token, resources=fake_robot_resources())
    obs.accept_consent(); obs.finish_instructions()
    while obs.step().kind == "target":
        t = obs.step().target
        obs.slider(1.0, t.task, False, action_key=f"x{t.target_id}{t.real_attempts}", target_id=t.target_id)
    step = obs.step()
    assert step.kind == "questionnaire"
    at = _past_ended(_app(token=reg.token))
    for item, _, _ in step.items:
        at.radio(key=f"q-{step.method}-{item}").set_value(4)
    next(b for b in at.button if b.label == "Submit").click().run()
    rows = _count(app_env, m.QuestionnaireAnswer)
    assert rows == len(step.items)
    eng = at.session_state["engine"]  # the second click of a double click, reaching the server late
    eng.submit_questionnaire(step.method, {item: 4 for item, _, _ in step.items}, {})
    assert _count(app_env, m.QuestionnaireAnswer) == rows
    while obs.step().kind != "final":  # the other method, done by the observer
        s = obs.step()
        if s.kind == "target":
            t = s.target
            obs.slider(1.0, t.task, False, action_key=f"y{t.target_id}{t.real_attempts}", target_id=t.target_id)
        else:
            obs.submit_questionnaire(s.method, {item: 4 for item, _, _ in s.items}, {})
    _past_ended(at.run())
    final = obs.step()
    at.radio(key="final_pref").set_value(final.labels[0])
    at.text_area(key="final_comments").input("fine")
    next(b for b in at.button if b.label == "Finish").click().run()
    opens = _count(app_env, m.OpenAnswer, m.OpenAnswer.method == "final")
    assert opens == 2 and "Thank you!" in _texts(at)
    eng.submit_final(final.choices[0], "fine")  # the double submit
    assert _count(app_env, m.OpenAnswer, m.OpenAnswer.method == "final") == opens


def test_console_action_on_a_participant_deleted_elsewhere_shows_them_gone(app_env) -> None:
    enrollment.register_participant(app_env, "C09", "robot", now=utcnow())
    at = _console("robot", "C09")
    enrollment.delete_participant(app_env, "C09", now=utcnow())  # e.g. from the CLI or another console
    at.button(key="wd-C09").click().run()
    assert not at.exception and "**C09**" not in _texts(at) and not any(b.key == "wd-C09" for b in at.button)
    assert _count(app_env, m.Participant) == 0


def test_console_prepare_shows_an_estimate_and_keeps_the_time_taken(app_env, monkeypatch, tmp_path) -> None:
    """Issue 33 item 7: the bar says the time elapsed and left (the documented 2-core time first,
    then how long the last preparation here took), never goes back when a seed is retried, and
    the models_prepared event keeps the seconds (main: the trainer's message only)."""
    from types import SimpleNamespace

    from study.app import console, prepare_eta

    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path / "models"))
    clock = [1000.0]
    monkeypatch.setattr(console, "time", SimpleNamespace(time=lambda: clock[0]))
    shown: list[tuple[float, str]] = []

    class Recording(prepare_eta.MonotoneBar):
        def update(self, fraction, text):
            super().update(fraction, text)
            shown.append((self.value, text))

    monkeypatch.setattr(prepare_eta, "MonotoneBar", Recording)

    def relay(fn, *args, progress=None, tick=None, **kw):  # every report relayed (workers: tested apart)
        clock[0] += 5.0
        tick()  # a poll without a report: the time elapsed moves on
        return fn(*args, progress=progress, **kw)

    monkeypatch.setattr(console.workers, "call_with_progress", relay)
    prepared = []

    def fake_prepare(code, progress=None, **kw):
        clock[0] += 55.0
        progress(0.5, "training PECAN (seed 0)")
        clock[0] += 30.0
        progress(0.1, "training PECAN (seed 1)")  # a retried seed reports from the start again
        clock[0] += 30.0
        progress(1.0, "models ready")
        prepared.append(code)

    monkeypatch.setattr(models, "prepare_robot_models", fake_prepare)
    monkeypatch.setattr(models, "robot_models_ready", lambda code: code in prepared)
    monkeypatch.setitem(console.prepare_eta.TYPICAL_S, "robot", 360.0)  # the arithmetic below
    for code in ("C10", "C11"):
        enrollment.register_participant(app_env, code, "robot", now=utcnow())
    at = _console("robot", "C10")
    at.button(key="prep-C10").click().run()
    assert shown[0] == (0.0, "starting · 0:00 elapsed · about 6:00 left (typically 6:00 on 2 cores)")
    assert shown[1] == (0.0, "starting · 0:05 elapsed · about 5:55 left (typically 6:00 on 2 cores)")
    assert shown[2] == (0.5, "training PECAN (seed 0) · 1:00 elapsed · about 5:00 left (typically 6:00 on 2 cores)")
    assert shown[3][0] == 0.5  # not back to 0.1
    assert shown[-1] == (1.0, "models ready · 2:00 elapsed · about 4:00 left (typically 6:00 on 2 cores)")
    assert event_log.recent_event_payloads(app_env, "models_prepared") == [{"domain": "robot", "seconds": 120.0}]
    shown.clear()
    at.selectbox(key="pick").set_value("C11").run()
    at.button(key="prep-C11").click().run()
    assert shown[0][1] == "starting · 0:00 elapsed · about 2:00 left (the last one here took 2:00)"
    assert "Models ready." in _texts(at)
