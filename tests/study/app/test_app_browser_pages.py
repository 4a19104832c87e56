"""Issue 17 in Chromium (real server, fake models): decision times from the browser's clock, every
participant page restored after a reload, the square at a 360 px phone width."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from sqlalchemy import select

from db import models as m
from db import enrollment, event_log
from db.models import utcnow
from db.session import init_db, session_scope
from study.engine import SessionEngine
from study.protocols import load_protocol
from study_browser_helpers import healthy, wait_for
from study_fakes import FAKES_APP, fake_driving_resources, fake_robot_resources

ROOT = Path(__file__).resolve().parents[3]
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-gpu", "--disable-component-update",
        "--disable-sync", "--no-first-run"]
pytestmark = [pytest.mark.browser, pytest.mark.slow,
              pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian's chromium is not installed")]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def server(tmp_path: Path):
    """`scripts/run_app.sh` on a free port with its own database (driving and robot studies)."""
    url = f"sqlite:///{tmp_path / 'pages.sqlite'}"
    engine = init_db(url)
    for sid in ("driving", "robot"):
        p = load_protocol(sid)
        enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    port = _free_port()
    env = dict(os.environ, PECAN_STUDY_DB_URL=url, PECAN_STUDY_RESOURCES=FAKES_APP, PORT=str(port), PY=sys.executable,
               PECAN_STUDY_ADMIN_PASSWORD="browser-test-pw", PECAN_STUDY_ADMIN_HASH_FILE=str(tmp_path / "h"))
    proc = subprocess.Popen(["bash", str(ROOT / "scripts" / "run_app.sh")], env=env, cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        wait_for(lambda: healthy(f"http://127.0.0.1:{port}"), 60, "the app's health check", poll=0.3)
        yield engine, f"http://127.0.0.1:{port}"
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        engine.dispose()


@pytest.fixture()
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        yield b
        b.close()


def _attempts(engine) -> list:
    with session_scope(engine, read_only=True) as s:
        return [(a.kind, a.latent_1, a.latent_2, a.decision_time_ms, a.decision_time_source)
                for a in s.scalars(select(m.Attempt).order_by(m.Attempt.id))]


def _participant(engine, study: str, avoid_corners: bool = False) -> tuple[SessionEngine, str]:
    """A participant past consent and instructions (PECAN first). With `avoid_corners`, one whose
    target no corner of the fakes' square reaches (they decode z to 71.5 + 30 zx km/h, 20 + 10 zy ft)."""
    for i in range(0, 40, 2):
        code = f"{study[0].upper()}{i:02d}"
        reg = enrollment.register_participant(engine, code, study, now=utcnow())
        enrollment.register_participant(engine, code + "x", study, now=utcnow())  # keep PECAN first for the next pair
        obs = SessionEngine.open(engine, reg.token, resources=fake_robot_resources() if study == "robot" else fake_driving_resources())
        obs.accept_consent(); obs.finish_instructions()
        t = obs.step().target
        if not avoid_corners or all(abs(t.style[0] - (71.5 + 30 * zx)) > 15 or abs(t.style[1] - (20 + 10 * zy)) > 5
                                    for zx in (-1, 1) for zy in (-1, 1)):
            return obs, reg.token
    raise AssertionError("no participant with an unreachable target")


def _stimulus_on_screen(page, n_images: int) -> None:
    """The page's `n_images` clips all loaded (the script run has delivered them) and its component running."""
    page.frame_locator("iframe[title*='browser_clock']").first.locator("body").wait_for(state="attached", timeout=30000)
    page.wait_for_function("n => [...document.images].length >= n && [...document.images].every(i => i.complete && i.naturalWidth > 0)",
                           arg=n_images, timeout=60000)


NOW = "performance.timeOrigin + performance.now()"
LAST_CLIP = ("performance.timeOrigin + Math.max(...performance.getEntriesByType('resource')"
             ".filter(e => e.initiatorType === 'img').map(e => e.responseEnd))")


def _square_box(page):
    rect = page.frame_locator("iframe[title*='browser_clock']").first.locator("rect[data-role='square']")
    rect.wait_for(timeout=30000)
    rect.scroll_into_view_if_needed()
    return rect.bounding_box()


def test_waiting_2_s_before_a_click_records_2_s_from_the_browsers_clock(server, browser) -> None:
    engine, base = server
    _, token = _participant(engine, "driving", avoid_corners=True)
    page = browser.new_page()
    page.goto(f"{base}/?token={token}")
    _stimulus_on_screen(page, 8)  # the four corners' clips in both tasks
    # the participant sees the page once its last clip arrived (the browser's own resource timing,
    # independent of the component): 2 s from there on the browser's clock
    ready = page.evaluate(LAST_CLIP)
    box = _square_box(page)
    page.wait_for_timeout(2000 - (page.evaluate(NOW) - ready))
    page.mouse.click(box["x"] + 0.5 * box["width"], box["y"] + 0.5 * box["height"])
    rows = wait_for(lambda: _attempts(engine))
    assert rows[0][4] == "browser" and rows[0][3] == pytest.approx(2000.0, abs=200.0), rows

    # the robot's Execute button is timed the same way (the invisible timer)
    _, rtoken = _participant(engine, "robot")
    page.goto(f"{base}/?token={rtoken}")
    page.get_by_role("button", name="Execute").wait_for(timeout=30000)
    page.frame_locator("iframe[title*='browser_clock']").first.locator("body").wait_for(state="attached", timeout=30000)
    # no clips before the first Execute: the page is on screen when its timer's frame arrived
    ready = page.evaluate(LAST_CLIP.replace("'img'", "'iframe'"))
    button = page.get_by_role("button", name="Execute")
    button.hover()
    page.wait_for_timeout(2000 - (page.evaluate(NOW) - ready))
    page.mouse.down(); page.mouse.up()
    rows = wait_for(lambda: len(_attempts(engine)) == 2 and _attempts(engine))
    assert rows[1][0] == "slider" and rows[1][4] == "browser" and rows[1][3] == pytest.approx(2000.0, abs=200.0), rows


def test_a_reload_restores_every_participant_page(server, browser) -> None:
    engine, base = server
    obs, token = _participant(engine, "driving", avoid_corners=True)
    page = browser.new_page()
    url = f"{base}/?token={token}"
    page.goto(url)
    _stimulus_on_screen(page, 8)
    box = _square_box(page)
    page.mouse.click(box["x"] + 0.02 * box["width"], box["y"] + 0.98 * box["height"])  # bottom left: not the target
    page.get_by_text("Your click 1").wait_for(timeout=30000)
    page.reload()
    page.get_by_text("Your click 1").wait_for(timeout=30000)  # the square page with the last result...
    _stimulus_on_screen(page, 2)
    assert page.locator("[data-testid='stImage'] img").count() == 2  # ...and its two clips
    t = obs.step().target
    obs.click(((t.style[0] - 71.5) / 30.0, (t.style[1] - 20.0) / 10.0), action_key="reach", target_id=t.target_id)
    page.reload()
    page.get_by_text("Target reached!").wait_for(timeout=30000)  # ended by the last attempt: kept until Continue
    page.reload()
    page.get_by_text("Target reached!").wait_for(timeout=30000)
    page.get_by_role("button", name="Continue").click()
    page.get_by_text("Questions about").wait_for(timeout=30000)
    radio = page.locator("[data-testid='stRadio']").first
    radio.get_by_text("6", exact=True).click()
    wait_for(lambda: event_log.session_event_payloads(engine, obs.session_id, "answer_draft"))
    page.reload()
    page.get_by_text("Questions about").wait_for(timeout=30000)
    assert page.locator("[data-testid='stRadio']").first.get_by_role("radio", name="6").is_checked()

    _, rtoken = _participant(engine, "robot")
    page.goto(f"{base}/?token={rtoken}")
    page.get_by_role("button", name="Execute").click()
    page.get_by_text("Executed on the simulated robot").first.wait_for(timeout=30000)
    page.reload()
    page.get_by_text("Executed on the simulated robot").first.wait_for(timeout=30000)


def test_the_square_fits_360_px_and_reaches_all_four_corners(server, browser) -> None:
    engine, base = server
    _, token = _participant(engine, "driving", avoid_corners=True)
    page = browser.new_page(viewport={"width": 360, "height": 740})
    page.goto(f"{base}/?token={token}")
    _stimulus_on_screen(page, 8)
    for n, (fx, fy) in enumerate(((0.01, 0.01), (0.99, 0.01), (0.01, 0.99), (0.99, 0.99))):
        box = _square_box(page)
        assert box["x"] >= 0 and box["x"] + box["width"] <= 360, box  # the whole square on screen
        page.mouse.click(box["x"] + fx * box["width"], box["y"] + fy * box["height"])
        wait_for(lambda: len(_attempts(engine)) == n + 1)
        page.get_by_text(f"Your click {n + 1}").wait_for(timeout=30000)
        _stimulus_on_screen(page, 2)
    corners = [(a[1], a[2]) for a in _attempts(engine)]
    assert corners == [(-1.0, 1.0), (1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
    # keyboard: focus the square, arrows move the cursor from the centre, Enter selects
    frame = page.frame_locator("iframe[title*='browser_clock']").first
    frame.locator("svg").focus()
    for _ in range(5):
        frame.locator("svg").press("Shift+ArrowRight")
    frame.locator("svg").press("ArrowDown")
    frame.locator("svg").press("Enter")
    wait_for(lambda: len(_attempts(engine)) == 5)
    assert _attempts(engine)[4][1:3] == (pytest.approx(1.0), pytest.approx(-0.04))
