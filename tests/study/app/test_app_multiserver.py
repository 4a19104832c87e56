"""Two app servers on one PostgreSQL (scripts/run_servers.py's layout), driven by concurrent
participants in Chromium: a participant whose connection moves to the other server resumes at the
same step, and a server killed mid-session loses no acknowledged click while its participants go
on on the other one. Counts are checked in the database."""

from __future__ import annotations

import asyncio
import importlib.util
import os
import sys
from pathlib import Path

import pytest
from sqlalchemy import select

from db import models as m
from db import enrollment
from db.models import utcnow
from db.session import init_db, session_scope
from study.protocols import load_protocol
from study_fakes import FAKES_APP

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-gpu", "--disable-component-update",
        "--disable-sync", "--no-first-run"]

pytestmark = [
    pytest.mark.browser, pytest.mark.postgres, pytest.mark.slow,  # two servers and three pages: ~1-2 min
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian's chromium is not installed"),
]


def _load(name: str, path: Path):
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


servers_mod = _load("pecan_run_servers", ROOT / "scripts" / "run_servers.py")
pg_mod = _load("pecan_db_pg_fixture", ROOT / "tests" / "db" / "conftest.py")  # the tests' throwaway PostgreSQL


@pytest.fixture(scope="module")
def pg_server():  # noqa: ANN201
    external = os.environ.get("PECAN_TEST_PG_URL")
    if external:
        server = pg_mod.PgServer(external)
    else:
        bin_dir = pg_mod.find_pg_bin()
        if bin_dir is None:
            pg_mod.postgres_missing()
        server = pg_mod.PgCluster(bin_dir)
    try:
        yield server
    finally:
        if isinstance(server, pg_mod.PgCluster):
            server.stop()


@pytest.fixture()
def pg_url(pg_server):  # noqa: ANN001, ANN201 - a fresh database per test (its own token key)
    url = pg_server.create_database()
    try:
        yield url
    finally:
        pg_server.drop_database(url)


def _attempts(engine, code: str) -> list[int]:
    with session_scope(engine, read_only=True) as s:
        q = (select(m.Attempt.number).join(m.Target, m.Attempt.target_id == m.Target.id)
             .join(m.Block, m.Target.block_id == m.Block.id).join(m.Session, m.Block.session_id == m.Session.id)
             .join(m.Participant, m.Session.participant_id == m.Participant.id)
             .where(m.Participant.code == code).order_by(m.Attempt.id))
        return list(s.scalars(q))


def _steps(engine) -> dict[str, str]:
    with session_scope(engine, read_only=True) as s:
        rows = s.execute(select(m.Participant.code, m.Session.current_step).join(
            m.Session, m.Session.participant_id == m.Participant.id))
        return {code: step for code, step in rows}


async def _click_square(page, fx: float, fy: float) -> None:
    """Click the square (issue 17's browser-clock component) at fractions of its box from the top left."""
    square = page.frame_locator("iframe[title*='browser_clock']").first.locator("rect[data-role='square']")
    try:
        await square.scroll_into_view_if_needed(timeout=90000)
    except Exception:
        print("PAGE", page.url, (await page.inner_text("body"))[:800])
        raise
    await page.wait_for_timeout(500)
    box = await square.bounding_box()
    await page.mouse.click(box["x"] + fx * box["width"], box["y"] + fy * box["height"])


def _miss(engine, code: str, z2: float) -> tuple[float, float]:
    """Where in the square (fractions of its box from the top left) a click misses `code`'s open
    target by 30 km/h (the fakes' speed is 70 + 30·z₁, +3 in the intersection; tolerance ±15), so
    the target stays open for the next click."""
    with session_scope(engine, read_only=True) as s:
        q = (select(m.Target.target_style_1).join(m.Block, m.Target.block_id == m.Block.id)
             .join(m.Session, m.Block.session_id == m.Session.id)
             .join(m.Participant, m.Session.participant_id == m.Participant.id)
             .where(m.Participant.code == code, m.Target.status == "open"))
        speed = s.scalars(q).one()
    z1 = ((speed + 30.0 if speed < 70.0 else speed - 30.0) - 70.0) / 30.0
    return (z1 + 1.0) / 2.0, (1.0 - z2) / 2.0


async def _start(page, url: str, token: str) -> None:
    await page.goto(f"{url}/?token={token}")
    # a server's first page imports the app (torch included): slow on a loaded machine
    await page.get_by_text("I have read the information above").click(timeout=120000)
    await page.get_by_role("button", name="Continue").click()
    await page.get_by_role("button", name="Start").click()
    await page.get_by_text("target 1 of 1").wait_for(timeout=90000)  # the target exists now


async def _click(page, n: int, where: tuple[float, float]) -> None:
    """Click the square and wait for the page to acknowledge click `n` (recorded by then)."""
    await _click_square(page, *where)
    await page.get_by_text(f"Your click {n}").first.wait_for(timeout=90000)


async def _move(page, url: str, token: str, last: int) -> None:
    """Open the participant's link on another server: the same target and its last click again."""
    await page.goto(f"{url}/?token={token}")
    try:
        await page.get_by_text("target 1 of 1").wait_for(timeout=90000)
        await page.get_by_text(f"Your click {last}").first.wait_for(timeout=90000)
    except Exception:
        print("PAGE", page.url, (await page.inner_text("body"))[:800])
        raise


def _two_free_ports() -> int:
    """A port that is free with the next one (run_servers.py uses base and base + 1)."""
    import socket

    for _ in range(50):
        base = servers_mod.free_port()
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", base + 1))
                return base
            except OSError:
                continue
    raise RuntimeError("no two consecutive free ports")


def _enrol(pg_url: str):  # noqa: ANN202 - (engine, codes, tokens)
    engine = init_db(pg_url)  # migrated once, before the servers start
    p = load_protocol("driving")
    enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    codes = ["M01", "M02", "M03"]
    tokens = {}
    for i, c in enumerate(codes):  # orders alternate (least used first): a filler takes each APReL-first order
        tokens[c] = enrollment.register_participant(engine, c, "driving", now=utcnow()).token
        enrollment.register_participant(engine, f"X{i:02d}", "driving", now=utcnow())
    return engine, codes, tokens


def _session(engine, codes: list[str], tokens: dict[str, str], a_url: str, b_url: str, kill_a) -> None:  # noqa: ANN001
    """M01, M02 on A and M03 on B click; M03 moves to A and clicks; `kill_a()`; all three go on on B."""
    from playwright.async_api import async_playwright

    async def run() -> None:
        async with async_playwright() as pw:
            browser = await pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
            pages = {c: await browser.new_page() for c in codes}
            # M01 and M02 on server A, M03 on server B, all at once
            home = {"M01": a_url, "M02": a_url, "M03": b_url}
            await asyncio.gather(*(_start(pages[c], home[c], tokens[c]) for c in codes))
            await asyncio.gather(*(_click(pages[c], 1, _miss(engine, c, 0.5)) for c in codes))
            # M03's connection moves to server A (a proxy re-routes it): resumes, clicks again
            await _move(pages["M03"], a_url, tokens["M03"], 1)
            await _click(pages["M03"], 2, _miss(engine, "M03", -0.5))
            kill_a()  # server A dies with three participants on it; every click was acknowledged
            await asyncio.gather(*(_move(pages[c], b_url, tokens[c], 2 if c == "M03" else 1) for c in codes))
            await asyncio.gather(*(_click(pages[c], 3 if c == "M03" else 2, _miss(engine, c, 0.0)) for c in codes))
            await browser.close()

    asyncio.run(run())


def _check(engine, codes: list[str]) -> None:  # noqa: ANN001
    assert {c: _attempts(engine, c) for c in codes} == {"M01": [1, 2], "M02": [1, 2], "M03": [1, 2, 3]}
    steps = _steps(engine)
    assert {steps[c] for c in codes} == {"pecan/test/0"}  # everyone still at the same step


def test_participants_move_between_servers_and_survive_a_killed_one(pg_url: str, tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PECAN_STUDY_TOKEN_KEY_FILE", str(tmp_path / "token.key"))  # this test and its servers
    engine, codes, tokens = _enrol(pg_url)
    env = dict(os.environ, PECAN_STUDY_RESOURCES=FAKES_APP, PECAN_STUDY_ADMIN_PASSWORD="multiserver-test-pw",
               PECAN_STUDY_ADMIN_HASH_FILE=str(tmp_path / "h"), PECAN_STUDY_WORKERS="1")
    a, b = (servers_mod.start_server(servers_mod.free_port(), pg_url, str(tmp_path / "models"), env,
                                     log=tmp_path / f"server{i}.log") for i in range(2))
    try:
        a.wait(), b.wait()
        _session(engine, codes, tokens, a.url, b.url, a.kill)
    finally:
        a.kill(), b.kill()
    _check(engine, codes)
    engine.dispose()


def test_run_servers_keeps_serving_when_one_of_two_is_killed(pg_url: str, tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """The same session on `scripts/run_servers.py` itself: server A's main process is SIGKILLed (a
    crash: no clean-up, its worker left to notice), B serves everyone on, the supervisor reports
    and restarts A, and on SIGTERM stops both and exits 0, the database untouched."""
    import re
    import signal
    import subprocess
    import threading

    import psutil

    monkeypatch.setenv("PECAN_STUDY_TOKEN_KEY_FILE", str(tmp_path / "token.key"))
    engine, codes, tokens = _enrol(pg_url)
    env = dict(os.environ, PECAN_STUDY_RESOURCES=FAKES_APP, PECAN_STUDY_ADMIN_PASSWORD="multiserver-test-pw",
               PECAN_STUDY_ADMIN_HASH_FILE=str(tmp_path / "h"), PECAN_STUDY_WORKERS="1", PYTHONPATH=str(ROOT))
    base = _two_free_ports()
    sup = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "run_servers.py"), "--servers", "2",
                            "--base-port", str(base), "--db-url", pg_url, "--models-dir", str(tmp_path / "models"),
                            "--log-dir", str(tmp_path / "logs")], env=env, cwd=tmp_path, text=True,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    lines: list[str] = []
    cond = threading.Condition()

    def read() -> None:
        for line in sup.stdout:
            with cond:
                lines.append(line.rstrip())
                cond.notify_all()

    threading.Thread(target=read, daemon=True).start()

    def wait_for(pattern: str, timeout: float = 180.0) -> re.Match:
        with cond:
            ok = cond.wait_for(lambda: any(re.search(pattern, x) for x in lines) or sup.poll() is not None, timeout)
            found = next((m for x in lines if (m := re.search(pattern, x))), None)
        assert ok and found, f"no {pattern!r} in:\n" + "\n".join(lines)
        return found

    try:
        a_pid = int(wait_for(rf"server http://127.0.0.1:{base} pid (\d+)").group(1))
        wait_for("Ctrl-C stops everything")
        a = psutil.Process(a_pid)
        a_url, b_url = f"http://127.0.0.1:{base}", f"http://127.0.0.1:{base + 1}"
        _session(engine, codes, tokens, a_url, b_url, lambda: a.send_signal(signal.SIGKILL))
        wait_for(rf"port {base} \(pid {a_pid}\) exited with code -9; restarting it \(still serving: {base + 1}\)")
        wait_for(rf"server {a_url} is back")
        assert sup.poll() is None
        sup.send_signal(signal.SIGTERM)
        assert sup.wait(60) == 0, "\n".join(lines)
    finally:
        if sup.poll() is None:
            os.killpg(sup.pid, signal.SIGKILL)
    _check(engine, codes)
    engine.dispose()
