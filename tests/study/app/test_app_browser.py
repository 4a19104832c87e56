"""The real server in Chromium: a click in the square lands in the database; a killed and
restarted server resumes the participant at the same step with nothing duplicated."""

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
from db import enrollment
from db.models import utcnow
from study_browser_helpers import healthy, wait_for
from study_fakes import FAKES_APP
from db.session import init_db, session_scope
from study.protocols import load_protocol

ROOT = Path(__file__).resolve().parents[3]
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-gpu", "--disable-component-update",
        "--disable-sync", "--no-first-run"]

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian's chromium is not installed"),
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """`scripts/run_app.sh` on a free port with its own database and fake models."""

    def __init__(self, env: dict[str, str]):
        self.env, self.proc, self.port = env, None, 0

    def start(self) -> "Server":
        self.port = _free_port()
        env = dict(self.env, PORT=str(self.port), PY=sys.executable)
        self.proc = subprocess.Popen(["bash", str(ROOT / "scripts" / "run_app.sh")], env=env, cwd=ROOT,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        wait_for(lambda: healthy(f"http://127.0.0.1:{self.port}"), 60, "the app's health check", poll=0.3)
        return self

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()


@pytest.fixture()
def setup(tmp_path: Path):
    url = f"sqlite:///{tmp_path / 'browser.sqlite'}"
    engine = init_db(url)
    p = load_protocol("driving")
    enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    reg = enrollment.register_participant(engine, "B01", "driving", now=utcnow())  # first enrollment: PECAN first
    env = dict(os.environ, PECAN_STUDY_DB_URL=url, PECAN_STUDY_RESOURCES=FAKES_APP,
               PECAN_STUDY_ADMIN_PASSWORD="browser-test-pw", PECAN_STUDY_ADMIN_HASH_FILE=str(tmp_path / "h"))
    server = Server(env)
    yield engine, reg, server
    server.kill()
    engine.dispose()


def _attempts(engine) -> list[tuple[int, float, float]]:
    with session_scope(engine, read_only=True) as s:
        return [(a.number, a.latent_1, a.latent_2) for a in s.scalars(select(m.Attempt).order_by(m.Attempt.id))]


def _square_frame(page):
    """The square component's frame (the page's browser-clock component in square mode)."""
    frame = page.frame_locator("iframe[title*='browser_clock']").first
    frame.locator("rect[data-role='square']").wait_for(timeout=30000)
    return frame


def _square(page):
    """The square's box in page coordinates, once its clips are loaded."""
    rect = _square_frame(page).locator("rect[data-role='square']")
    rect.scroll_into_view_if_needed(timeout=30000)
    try:
        page.wait_for_function("() => [...document.images].every(i => i.complete)", timeout=30000)
    except Exception:
        page.screenshot(path="/tmp/browser_fail.png", full_page=True)
        raise
    page.wait_for_timeout(300)
    return rect.bounding_box()


def test_click_in_square_then_restart_resumes(setup) -> None:
    from playwright.sync_api import sync_playwright

    engine, reg, server = setup
    server.start()
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        page = browser.new_page()
        page.goto(f"http://127.0.0.1:{server.port}/?token={reg.token}")
        page.get_by_text("I have read the information above").click()
        page.get_by_role("button", name="Continue").click()
        page.get_by_role("button", name="Start").click()
        box = _square(page)
        # upper right quarter of the square: z ≈ (0.5, 0.5)
        page.mouse.click(box["x"] + 0.75 * box["width"], box["y"] + 0.25 * box["width"])
        rows = wait_for(lambda: _attempts(engine))
        assert len(rows) == 1 and rows[0][1] == pytest.approx(0.5, abs=0.05) and rows[0][2] == pytest.approx(0.5, abs=0.05)
        page.get_by_text("Your click 1").wait_for(timeout=20000)

        server.kill()  # SIGKILL mid-session
        server.start()
        page.goto(f"http://127.0.0.1:{server.port}/?token={reg.token}")
        page.get_by_text("target 1 of 1").wait_for(timeout=30000)
        page.get_by_text("Your click 1").wait_for(timeout=20000)  # the recorded click is shown again
        assert len(_attempts(engine)) == 1  # nothing duplicated by the reload
        box = _square(page)
        page.mouse.click(box["x"] + 0.2 * box["width"], box["y"] + 0.8 * box["width"])
        rows = wait_for(lambda: len(_attempts(engine)) == 2 and _attempts(engine))
        assert [r[0] for r in rows] == [1, 2] and rows[1][1] < -0.4 and rows[1][2] < -0.4
        browser.close()
    with session_scope(engine, read_only=True) as s:
        assert s.scalar(select(m.Session.current_step)) == "pecan/test/0"


def _z_to_pixel(box, z) -> tuple[float, float]:
    """The page position of square point z = (z1, z2) in [-1, 1]² (z2 up)."""
    return box["x"] + (z[0] + 1) / 2 * box["width"], box["y"] + (1 - (z[1] + 1) / 2) * box["width"]


@pytest.mark.slow  # about 60 s on the shared 2-core machine
def test_two_views_of_one_participant_clicking(setup) -> None:
    """Issue 19: two Chromium pages of one participant click the same target in turns (the second
    view's n-th click meets the first view's under the same action key: the recorded one wins and
    the second view says the session continues in another window), then one view reaches the
    target; the other view's next click, on the finished target, is refused with "this session
    continues in another window". In the database: no target closed without its successful
    attempt, no attempt on a step it was not made on (none after the target's success, none on
    the next target)."""
    from playwright.sync_api import sync_playwright

    engine, reg, server = setup
    server.start()
    url = f"http://127.0.0.1:{server.port}/?token={reg.token}"
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        a, b = browser.new_page(), browser.new_page()
        a.goto(url)
        a.get_by_text("I have read the information above").click()
        a.get_by_role("button", name="Continue").click()
        a.get_by_role("button", name="Start").click()
        box_a = _square(a)
        b.goto(url)  # the second view opens on the same step
        b.get_by_text("target 1 of 1").wait_for(timeout=30000)
        box_b = _square(b)
        with session_scope(engine, read_only=True) as s:
            target = s.scalars(select(m.Target)).one()
            style = (target.target_style_1, target.target_style_2)
        hit = ((style[0] - 71.5) / 30.0, (style[1] - 20.0) / 10.0)  # the fake model (tests/study/fakes.py)
        miss = (-0.9 if hit[0] > 0 else 0.9, -0.9 if hit[1] > 0 else 0.9)
        for i in range(3):  # both views click, without waiting for each other
            a.bring_to_front()
            a.mouse.click(*_z_to_pixel(_square(a), (miss[0], miss[1] * (0.9 - 0.1 * i))))
            b.bring_to_front()
            b.mouse.click(*_z_to_pixel(_square(b), (miss[0] * (0.9 - 0.1 * i), miss[1])))
            wait_for(lambda: len(_attempts(engine)) > i, timeout=30)
        a.wait_for_timeout(2000)  # let the last clicks land
        a.bring_to_front()
        a.mouse.click(*_z_to_pixel(_square(a), hit))
        wait_for(lambda: _target_status(engine) == "succeeded", timeout=30)
        a.get_by_text("Target reached").wait_for(timeout=20000)
        before = len(_attempts(engine))
        b.bring_to_front()
        b.mouse.click(*_z_to_pixel(_square(b), (0.0, 0.0)))  # the stale view acts on the finished target
        b.get_by_text("continues there").wait_for(timeout=30000)
        assert len(_attempts(engine)) == before  # recorded nowhere
        browser.close()
    with session_scope(engine, read_only=True) as s:
        for t in s.scalars(select(m.Target)):
            attempts = sorted(t.attempts, key=lambda x: x.number)
            assert [x.number for x in attempts] == list(range(1, len(attempts) + 1))
            if t.status == "succeeded":
                assert attempts and attempts[-1].success and not any(x.success for x in attempts[:-1])
                assert all(x.acted_at <= t.finished_at for x in attempts)
            kinds = {x.kind for x in attempts}
            assert kinds <= ({"click"} if t.block.method == "pecan" else {"query"}), kinds


def _target_status(engine) -> str:
    with session_scope(engine, read_only=True) as s:
        return s.scalars(select(m.Target.status)).first()
