"""Speed in Chromium against the real server (issue 17): click in the square -> both result clips
on screen, with 1 and with 4 participants clicking at once, and the robot's Preview / Execute ->
clip on screen for both slider methods.

Targets: click -> clips <= 1.0 s median and <= 2 s p95 with 4 at once; robot <= 3 s p95. Timed in
the browser itself: from the press (performance.now() just before the click is dispatched) to the
first animation frame after the result's text and every image of the page are loaded. The machine
is shared: the load average is printed beside the figures.

    .venv/bin/python benchmarks/speed/bench_browser.py [--clicks 12] [--robot-actions 6] [--fakes]

Real models by default (the trained driving model; the robot needs a prepared participant folder,
`--robot-code`, under $PECAN_STUDY_MODELS_DIR or data/models); `--fakes` serves the test fakes
(tests/study/fakes.py) to time the app without the models.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from db import enrollment  # noqa: E402
from db.models import utcnow  # noqa: E402
from db.session import init_db  # noqa: E402
from study.protocols import load_protocol  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-gpu", "--disable-component-update",
        "--disable-sync", "--no-first-run"]
FAKES = f"{ROOT / 'tests' / 'study' / 'fakes.py'}:app_resources"
NOW = "performance.timeOrigin + performance.now()"
IMAGES = "[...document.images].map(i => i.src)"
FRESH = {"click": 2, "robot": 1}  # new clips a result brings (the fakes' clips all look alike: 0)
# resolves when the result text is on the page with at least `fresh` images that were not there
# before the press (clips are content-addressed: a new clip is a new URL), every image loaded:
# the time of the frame after that, in ms on the browser's clock
SHOWN = """async ([text, before, fresh]) => {
  const old = new Set(before);
  const ready = () => document.body.innerText.includes(text)
                && [...document.images].filter(i => !old.has(i.src)).length >= fresh
                && [...document.images].every(i => i.complete && i.naturalWidth > 0);
  const give_up = performance.now() + 120000;
  while (!ready()) {
    if (performance.now() > give_up) throw new Error("not on screen within 120 s: " + text);
    await new Promise(r => setTimeout(r, 10));
  }
  await new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)));
  return performance.timeOrigin + performance.now();
}"""


def _p95(xs: list[float]) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(0.95 * (len(xs) - 1))))]


def _summary(name: str, xs: list[float], median_target: float | None, p95_target: float) -> str:
    if not xs:
        return f"{name:44s} no samples"
    med, p95 = statistics.median(xs), _p95(xs)
    ok = (median_target is None or med <= median_target) and p95 <= p95_target
    want = (f"median <= {median_target:.1f} s, " if median_target is not None else "") + f"p95 <= {p95_target:.0f} s"
    return (f"{name:44s} median {med:5.2f} s  p95 {p95:5.2f} s  max {max(xs):5.2f} s  n={len(xs):3d}  "
            f"[{want}: {'ok' if ok else 'MISSED'}]")


class Server:
    def __init__(self, url: str, fakes: bool):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        env = dict(os.environ, PECAN_STUDY_DB_URL=url, PORT=str(self.port), PY=sys.executable,
                   PECAN_STUDY_ADMIN_PASSWORD="bench-password")
        if fakes:
            env["PECAN_STUDY_RESOURCES"] = FAKES
        self.proc = subprocess.Popen(["bash", str(ROOT / "scripts" / "run_app.sh")], env=env, cwd=ROOT,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        deadline = time.time() + 120
        while True:
            try:
                if urllib.request.urlopen(f"http://127.0.0.1:{self.port}/_stcore/health", timeout=2).read() == b"ok":
                    return
            except OSError:
                if time.time() > deadline:
                    raise RuntimeError("the app did not start within 120 s")
                time.sleep(0.3)

    def stop(self) -> None:
        os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait()


async def _square_box(page):
    rect = page.frame_locator("iframe[title*='browser_clock']").first.locator("rect[data-role='square']")
    await rect.wait_for(timeout=180000)
    await page.evaluate(SHOWN, ["What the corners", [], 8])  # the corners' clips (first use renders them)
    return await rect.bounding_box()


async def _participant_clicks(browser, url: str, clicks: int, seed: int, out: list[float]) -> None:
    """One participant clicking `clicks` times along the square's left edge (far from most targets)."""
    page = await browser.new_page(viewport={"width": 1400, "height": 1000})
    await page.goto(url)
    try:
        box = await _square_box(page)
    except Exception:
        await page.screenshot(path=str(Path(tempfile.gettempdir()) / f"bench_browser_square_{seed}.png"), full_page=True)
        raise
    for i in range(clicks):
        if await page.get_by_text("Target reached!").count():
            break
        fy = 0.05 + 0.9 * (((seed * 7 + i * 13) % 23) / 22)
        before = await page.evaluate(IMAGES)
        t0 = await page.evaluate(NOW)
        await page.mouse.click(box["x"] + 3 + (i % 4), box["y"] + fy * box["height"])
        try:
            t1 = await page.evaluate(SHOWN, [f"Your click {i + 1}", before, FRESH["click"]])
        except Exception:
            await page.screenshot(path=str(Path(tempfile.gettempdir()) / f"bench_browser_click_{seed}_{i}.png"), full_page=True)
            raise
        out.append((t1 - t0) / 1000.0)
        await page.wait_for_timeout(300)
    await page.close()


async def _robot_actions(browser, url: str, n: int, out: dict[str, list[float]]) -> None:
    """Preview (where allowed) and Execute on the robot page, `n` of each, timed to the clip."""
    page = await browser.new_page(viewport={"width": 1400, "height": 1000})
    await page.goto(url)
    try:
        execute, go_on = page.get_by_role("button", name="Execute"), page.get_by_role("button", name="Continue")
        await execute.or_(go_on).wait_for(timeout=180000)
        if await go_on.count():  # the last target of the previous method waits for Continue
            await go_on.click()
            await execute.wait_for(timeout=180000)
    except Exception:
        await page.screenshot(path=str(Path(tempfile.gettempdir()) / "bench_browser_robot.png"), full_page=True)
        raise
    done = 0
    while done < n:
        if await page.get_by_role("button", name="Continue").count():
            await page.get_by_role("button", name="Continue").click()
            await page.get_by_role("button", name="Execute").wait_for(timeout=60000)
        slider = page.get_by_role("slider")
        if await slider.count():  # a new position each round: a new motion, a new clip
            for _ in range(7):
                await slider.first.press("ArrowRight")
            await page.wait_for_timeout(1500)
        for label in ("Preview", "Execute"):
            button = page.get_by_role("button", name=label)
            if await button.count() == 0 or await button.is_disabled():
                continue
            before = await page.evaluate(IMAGES)
            t0 = await page.evaluate(NOW)
            await button.click()
            t1 = await page.evaluate(SHOWN, ["", before, FRESH["robot"]])
            out[label].append((t1 - t0) / 1000.0)
            await page.wait_for_timeout(300)
        done += 1
    await page.close()


async def _run(args, base: str, tokens: dict[str, list[str]]) -> dict[str, list[float]]:
    from playwright.async_api import async_playwright

    results: dict[str, list[float]] = {}
    async with async_playwright() as pw:
        browser = await pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        one: list[float] = []
        await _participant_clicks(browser, f"{base}/?token={tokens['driving'][0]}", args.clicks, 0, one)
        results["click -> both clips, 1 participant"] = one
        four: list[float] = []
        await asyncio.gather(*(_participant_clicks(browser, f"{base}/?token={tok}", args.clicks, k + 1, four)
                               for k, tok in enumerate(tokens["driving"][1:5])))
        results["click -> both clips, 4 at once"] = four
        if tokens.get("robot"):
            method, tok = tokens["robot"]
            for _ in range(2):  # both slider methods of one participant, in their order
                robot: dict[str, list[float]] = {"Preview": [], "Execute": []}
                await _robot_actions(browser, f"{base}/?token={tok}", args.robot_actions, robot)
                results[f"robot {method} Preview -> clip"] = robot["Preview"]
                results[f"robot {method} Execute -> clip"] = robot["Execute"]
                if len(results) < 6:
                    method = await asyncio.to_thread(_advance, args.engine, tok, args.loader)
        await browser.close()
    return results


def _loader(fakes: bool):
    """The session resources the server serves: the test fakes or the trained models."""
    if fakes:
        from study.app import dev

        return dev._import(FAKES)
    from study.models import load_resources

    return load_resources


def _advance(engine, token: str, loader) -> str:
    """Finish the robot participant's current method (every target executed until it ends, then
    the questionnaire) so the page shows the other method; returns that method."""
    import uuid

    from study.engine import SessionEngine

    eng = SessionEngine.open(engine, token, resources=loader)
    first = eng.step().method
    for _ in range(200):
        step = eng.step()
        if step.kind == "target" and step.method != first:
            return step.method
        if step.kind == "questionnaire":
            eng.submit_questionnaire(step.method, {i: 4 for i, _, _ in step.items}, {})
        elif step.kind == "target":
            eng.slider(0.0, step.target.task, False, action_key=uuid.uuid4().hex)
    raise RuntimeError("the robot session did not reach its second method")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clicks", type=int, default=12, help="clicks per participant")
    ap.add_argument("--robot-actions", type=int, default=6, help="Preview + Execute rounds per robot method")
    ap.add_argument("--robot-code", default="sim-robot-0-001", help="a participant whose robot models are prepared")
    ap.add_argument("--fakes", action="store_true", help="serve the test fakes instead of the trained models")
    args = ap.parse_args()
    if args.fakes:
        FRESH.update(click=0, robot=0)
    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'bench.sqlite'}"
        engine = init_db(url)
        tokens: dict[str, list] = {"driving": []}
        for sid in ("driving", "robot"):
            p = load_protocol(sid)
            enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
        from study.engine import SessionEngine

        args.engine, args.loader = engine, _loader(args.fakes)
        for i in range(5):  # even enrollments: PECAN (the square) first
            reg = enrollment.register_participant(engine, f"BB{i:02d}", "driving", now=utcnow())
            enrollment.register_participant(engine, f"BB{i:02d}x", "driving", now=utcnow())
            eng = SessionEngine.open(engine, reg.token, resources=args.loader)
            eng.accept_consent(); eng.finish_instructions()
            tokens["driving"].append(reg.token)
        try:
            reg = enrollment.register_participant(engine, args.robot_code if not args.fakes else "BR01", "robot", now=utcnow())
            eng = SessionEngine.open(engine, reg.token, resources=args.loader)
            eng.accept_consent(); eng.finish_instructions()
            tokens["robot"] = (eng.step().method, reg.token)
        except Exception as exc:  # no prepared robot models: the robot part is skipped, said so
            print(f"robot part skipped: {exc}")
        server = Server(url, args.fakes)
        try:
            load0 = os.getloadavg()
            results = asyncio.run(_run(args, f"http://127.0.0.1:{server.port}", tokens))
            load1 = os.getloadavg()
        finally:
            server.stop()
            engine.dispose()
    print(f"models: {'test fakes' if args.fakes else 'trained'}; load average before {load0[0]:.1f} "
          f"after {load1[0]:.1f} (1 min; {os.cpu_count()} CPUs, shared machine)")
    ok = True
    for name, xs in results.items():
        if "robot" in name:
            line = _summary(name, xs, None, 3.0)
        elif "4 at once" in name:
            line = _summary(name, xs, 1.0, 2.0)
        else:
            line = _summary(name, xs, 1.0, 2.0)
        ok &= "MISSED" not in line and bool(xs)
        print(line)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
