"""Issue 17 in real Chromium: the console after withdraw, delete and prepare (and its login kept
across a reload), and a participant who does not consent.

The server is `scripts/run_app.sh` on a free port with its own SQLite file and the tests' fake
models, started as tests/study/app/test_app_browser.py does (its `Server` is loaded from that file).
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import pytest
from sqlalchemy import func, select

from db import models as m
from db import enrollment
from db.models import utcnow
from db.session import init_db, session_scope
from study.protocols import load_protocol
from study_browser_helpers import wait_for
from study_fakes import FAKES_APP

_spec = importlib.util.spec_from_file_location("pecan_browser_helpers", Path(__file__).with_name("test_app_browser.py"))
_helpers = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = _helpers
_spec.loader.exec_module(_helpers)
CHROMIUM, ARGS, Server = _helpers.CHROMIUM, _helpers.ARGS, _helpers.Server

PW = "browser-console-pw"
pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian's chromium is not installed"),
]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """One server for the module's tests (starting one takes most of a test's time)."""
    tmp = tmp_path_factory.mktemp("console")
    url = f"sqlite:///{tmp / 'console.sqlite'}"
    engine = init_db(url)
    for sid in ("driving", "robot"):
        p = load_protocol(sid)
        enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    env = dict(os.environ, PECAN_STUDY_DB_URL=url, PECAN_STUDY_RESOURCES=FAKES_APP,
               PECAN_STUDY_ADMIN_PASSWORD=PW, PECAN_STUDY_ADMIN_HASH_FILE=str(tmp / "h"),
               PECAN_STUDY_SESSION_KEY_FILE=str(tmp / "session.key"),
               PECAN_STUDY_MODELS_DIR=str(tmp / "models"))
    srv = Server(env).start()
    yield engine, srv
    srv.kill()
    engine.dispose()


@pytest.fixture()
def world(server):
    return server


def _browser(pw):
    return pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)


def _status(engine, code: str):
    with session_scope(engine, read_only=True) as s:
        return s.scalar(select(m.Session.status).join(m.Participant).where(m.Participant.code == code))


def _log_in(page, port: int) -> None:
    page.goto(f"http://127.0.0.1:{port}/")
    page.locator("input[type=password]").fill(PW)
    page.get_by_role("button", name="Log in").click()
    page.get_by_role("tab", name="Participants").wait_for(timeout=30000)


def _pick(page, study: str, code: str) -> None:
    """Choose the study and the participant in the console's two select boxes."""
    from playwright.sync_api import expect

    page.get_by_role("combobox", name="Study").click()
    page.get_by_role("option", name=study, exact=True).click()
    page.get_by_text(load_protocol(study).title, exact=True).wait_for(timeout=30000)
    box = page.get_by_role("combobox", name="Participant")
    expect(box).to_be_enabled(timeout=30000)
    panel = page.get_by_text(f"{code} —")
    for _ in range(4):  # a rerun of the page may close the list while it opens: try again
        if panel.count():
            return
        page.wait_for_timeout(500)
        box.click()
        try:
            page.get_by_role("option", name=code, exact=True).click(timeout=5000)
            panel.wait_for(timeout=15000)
        except Exception:
            page.keyboard.press("Escape")
    if not panel.count():
        page.screenshot(path="/tmp/console_pick_fail.png", full_page=True)
        raise AssertionError(f"could not pick {code} in the console")


def test_console_after_withdraw_and_delete_and_login_kept_on_reload(world) -> None:
    from playwright.sync_api import expect, sync_playwright

    engine, server = world
    for code in ("W01", "W02"):
        enrollment.register_participant(engine, code, "robot", now=utcnow())
    with sync_playwright() as pw:
        browser = _browser(pw)
        page = browser.new_page()
        _log_in(page, server.port)
        wait_for(lambda: any(c["name"] == "pecan_console" for c in page.context.cookies()))
        cookie = next(c for c in page.context.cookies() if c["name"] == "pecan_console")
        assert cookie["expires"] == -1 and cookie["sameSite"] == "Strict"  # a browser-session cookie
        page.reload()  # the signed cookie keeps this browser logged in
        page.get_by_role("tab", name="Participants").wait_for(timeout=30000)
        expect(page.locator("input[type=password]")).to_have_count(0)
        _pick(page, "robot", "W01")
        page.get_by_role("button", name="Mark withdrawn").click()
        page.get_by_text("status: withdrawn").wait_for(timeout=30000)
        expect(page.get_by_text("status: registered")).to_have_count(0)
        expect(page.get_by_role("button", name="Mark withdrawn")).to_have_count(0)
        assert _status(engine, "W01") == "withdrawn"
        page.get_by_role("button", name="Reinstate W01 (undo the withdrawal)").click()
        page.get_by_text("status: registered").wait_for(timeout=30000)
        assert _status(engine, "W01") == "registered"
        page.get_by_text("Yes, delete all data of W01").click()
        page.get_by_role("button", name="Delete data").click()
        page.get_by_text("All data of W01 deleted.").wait_for(timeout=30000)
        expect(page.get_by_text("W01 —")).to_have_count(0)
        expect(page.get_by_text("?token=")).to_have_count(0)  # no panel, no link until one is picked
        expect(page.get_by_role("button", name="Delete data")).to_have_count(0)
        with session_scope(engine, read_only=True) as s:
            assert s.scalar(select(func.count()).select_from(m.Participant).where(m.Participant.code == "W01")) == 0
        browser.close()


def test_consent_decline_in_chromium(world) -> None:
    from playwright.sync_api import expect, sync_playwright

    engine, server = world
    reg = enrollment.register_participant(engine, "D01", "driving", now=utcnow())
    with sync_playwright() as pw:
        browser = _browser(pw)
        page = browser.new_page()
        page.goto(f"http://127.0.0.1:{server.port}/?token={reg.token}")
        page.get_by_text("Investigator:").wait_for(timeout=30000)
        page.get_by_role("button", name="I do not consent").click()
        page.get_by_text("You chose not to take part").wait_for(timeout=30000)
        expect(page.get_by_role("button")).to_have_count(0)
        assert _status(engine, "D01") == "declined"
        with session_scope(engine, read_only=True) as s:
            kinds = s.scalars(select(m.Event.kind).where(m.Event.session_id == reg.session_id)).all()
        page.reload()
        page.get_by_text("You chose not to take part").wait_for(timeout=30000)
        with session_scope(engine, read_only=True) as s:
            assert s.scalars(select(m.Event.kind).where(m.Event.session_id == reg.session_id)).all() == kinds
            assert s.scalar(select(func.count()).select_from(m.Block)) == 0
        assert kinds.count("consent_declined") == 1 and "consent_accepted" not in kinds
        browser.close()


@pytest.mark.slow
def test_console_after_prepare_shows_ready_only(world) -> None:
    """Real preparation of the driving model (the data set is built on first use, then ~5 s of
    training): afterwards the panel says ready, never "not prepared" above "Models ready."."""
    from playwright.sync_api import expect, sync_playwright

    engine, server = world
    enrollment.register_participant(engine, "M01", "driving", now=utcnow())
    with sync_playwright() as pw:
        browser = _browser(pw)
        page = browser.new_page()
        _log_in(page, server.port)
        _pick(page, "driving", "M01")
        page.get_by_text("Models: not prepared").wait_for(timeout=30000)
        page.get_by_role("button", name="Prepare models").click()
        page.get_by_text("Models ready.").wait_for(timeout=540_000)
        page.get_by_text("Models: ready").wait_for(timeout=30000)
        expect(page.get_by_text("Models: not prepared")).to_have_count(0)
        expect(page.get_by_role("button", name="Retrain models")).to_have_count(1)
        browser.close()


def test_console_panel_is_live_and_survives_a_reload(world) -> None:
    """Issue 33: the panel's status follows the participant without a click (main: "not started"
    until the experimenter clicked something), and a reload keeps the study picked, the
    participant and the link issued (main: the first study, no participant, no link)."""
    from playwright.sync_api import expect, sync_playwright

    from study.engine import SessionEngine
    from study_fakes import fake_driving_resources

    engine, server = world
    with sync_playwright() as pw:
        browser = _browser(pw)
        page = browser.new_page()
        _log_in(page, server.port)
        page.get_by_role("combobox", name="Study").click()
        page.get_by_role("option", name="followup", exact=True).click()  # not the first study
        page.get_by_text(load_protocol("followup").title, exact=True).wait_for(timeout=30000)
        page.get_by_label("New participant code").fill("L01")
        page.get_by_role("button", name="Register").click()
        page.get_by_text("L01 —").wait_for(timeout=30000)
        link = page.locator("code", has_text="?token=").first.inner_text()
        token = link.split("token=", 1)[1].strip()
        page.get_by_text("status: registered").wait_for(timeout=30000)
        expect(page.get_by_role("button", name="Skip practice")).to_be_disabled()

        eng = SessionEngine.open(engine, token, resources=fake_driving_resources())
        eng.accept_consent(); eng.finish_instructions()  # the participant reaches the practice
        assert "/practice/" in eng.step().id
        page.get_by_text("status: in_progress").wait_for(timeout=20000)  # within the 5 s refresh
        expect(page.get_by_role("button", name="Skip practice")).to_be_enabled(timeout=20000)

        page.reload()
        page.get_by_text("L01 —").wait_for(timeout=30000)  # the study and the participant kept
        page.get_by_text(load_protocol("followup").title, exact=True).wait_for(timeout=30000)
        expect(page.locator("code", has_text="?token=")).to_have_text(link)  # the link kept
        assert "study=followup" in page.url and "participant=L01" in page.url and "token" not in page.url
        browser.close()
