"""Speed of the study app's two interactive paths, measured through the session engine.

1. PECAN click: decode z for both tasks, measure both styles, record the attempt (SQLite), and
   render both tasks' GIFs (what the page shows) — target ≤ 1.5 s.
2. APReL: the next query after an answer (belief rebuilt/updated + query selection over the
   176-style pool, 15,400 pairs) — target ≤ 1 s; also the answer itself (update + learned
   behaviour + record).

Uses the real driving PECAN model (trained once and cached by study.models), the real
highway-env measure and renderer, and a temporary SQLite database. Prints medians over runs.
`--browser` also measures, in headless Chromium against the real server, the time from a click in
the square to the result text and images on screen.

    .venv/bin/python benchmarks/speed/bench_app.py [--runs 15] [--browser]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")

import numpy as np  # noqa: E402

from db import enrollment  # noqa: E402
from db.session import init_db  # noqa: E402
from db.models import utcnow  # noqa: E402
from study import models  # noqa: E402
from study.engine import SessionEngine  # noqa: E402
from study.protocols import load_protocol  # noqa: E402


def _session(engine, code: str, first: str) -> SessionEngine:
    """A driving session of `code` at its first target of method `first`."""
    p = load_protocol("followup")
    enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    while True:
        reg = enrollment.register_participant(engine, code, "followup", now=utcnow())
        if reg.condition_order[0] == first:
            break
        code += "x"
    eng = SessionEngine.open(engine, reg.token, resources=models.load_resources)
    eng.accept_consent()
    eng.finish_instructions()
    eng.skip_practice()
    return eng


def bench_clicks(eng: SessionEngine, runs: int, rng: np.random.Generator) -> dict[str, list[float]]:
    from study.envs.driving import render_trajectory

    res = eng.resources
    times: dict[str, list[float]] = {"engine (decode+measure+record)": [], "render 2 GIFs": [], "total": []}
    for i in range(runs):
        z = rng.uniform(-1, 1, 2)
        t0 = time.perf_counter()
        r = eng.click(z, action_key=f"bench-click-{i}-{rng.integers(1 << 30)}")
        t1 = time.perf_counter()
        for task, states in r.trajectories.items():
            render_trajectory(states, task, res.dt, fmt="gif")
        t2 = time.perf_counter()
        times["engine (decode+measure+record)"].append(t1 - t0)
        times["render 2 GIFs"].append(t2 - t1)
        times["total"].append(t2 - t0)
        if r.target_status != "open":
            eng.step()
    return times


def bench_queries(eng: SessionEngine, runs: int, rng: np.random.Generator) -> dict[str, list[float]]:
    times: dict[str, list[float]] = {"next query": [], "answer (update+learned+record)": []}
    for i in range(runs):
        t0 = time.perf_counter()
        eng.next_query()
        t1 = time.perf_counter()
        r = eng.answer_query(int(rng.integers(2)), action_key=f"bench-q-{i}-{rng.integers(1 << 30)}")
        t2 = time.perf_counter()
        times["next query"].append(t1 - t0)
        times["answer (update+learned+record)"].append(t2 - t1)
        if r.target_status != "open":
            eng.step()
    return times


def bench_browser(runs: int) -> tuple[list[float], float]:
    """Click → result on screen (server + Streamlit + Chromium), seconds per click; and the seconds
    from the square on screen to the end of the page's first run (the eight corner clips drawn).

    The first click is made once that run ended: a click made earlier waits for it (with
    `runner.fastReruns = false` a browser event is handled after the current run), which measured
    the page's drawing, not the click (5.7 s for the first click at load 5 with a fixed 3 s wait)."""
    import socket
    import subprocess
    import sys
    import urllib.request

    from playwright.sync_api import sync_playwright

    root = Path(__file__).resolve().parents[2]
    times: list[float] = []
    drawn = float("nan")
    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'browser.sqlite'}"
        engine = init_db(url)
        p = load_protocol("followup")
        enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
        reg = enrollment.register_participant(engine, "BENCH-B", "followup", now=utcnow())  # first: PECAN first
        eng = SessionEngine.open(engine, reg.token, resources=models.load_resources)
        eng.accept_consent(); eng.finish_instructions(); eng.skip_practice()
        with socket.socket() as sock:
            sock.bind(("127.0.0.1", 0))
            port = sock.getsockname()[1]
        env = dict(os.environ, PECAN_STUDY_DB_URL=url, PECAN_STUDY_ADMIN_PASSWORD="bench-password", PORT=str(port), PY=sys.executable)
        proc = subprocess.Popen(["bash", str(root / "scripts" / "run_app.sh")], env=env, cwd=root,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        try:
            for _ in range(200):
                try:
                    urllib.request.urlopen(f"http://127.0.0.1:{port}/_stcore/health", timeout=2)
                    break
                except OSError:
                    time.sleep(0.3)
            with sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path="/usr/bin/chromium", headless=True, args=[
                    "--no-sandbox", "--disable-background-networking", "--disable-gpu",
                    "--disable-component-update", "--disable-sync", "--no-first-run"])
                page = browser.new_page(viewport={"width": 1400, "height": 1000})
                page.goto(f"http://127.0.0.1:{port}/?token={reg.token}")
                square = page.frame_locator("iframe[title*='browser_clock']").first.locator("rect[data-role='square']")
                square.wait_for(timeout=120000)
                t0 = time.perf_counter()
                page.wait_for_function("() => !document.querySelector(\"[data-testid='stStatusWidget']\") && "
                                       "[...document.images].length >= 8 && [...document.images].every(i => i.complete)",
                                       timeout=120000)
                drawn = time.perf_counter() - t0
                for i in range(runs):
                    box = square.bounding_box()
                    t0 = time.perf_counter()
                    # clicks along the left edge (slow, close gap): far from the targets
                    page.mouse.click(box["x"] + 3 + i % 5, box["y"] + box["width"] * (0.5 + 0.02 * (i % 20)))
                    page.get_by_text(f"Your click {i + 1}").wait_for(timeout=30000)
                    page.wait_for_function("![...document.images].some(im => !im.complete)", timeout=30000)
                    times.append(time.perf_counter() - t0)
                    if page.get_by_text("Continue").count():
                        break
                    page.wait_for_timeout(500)
                browser.close()
        finally:
            os.killpg(proc.pid, 9)
            engine.dispose()
    return times, drawn


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=15)
    ap.add_argument("--browser", action="store_true", help="also time click → result in Chromium")
    args = ap.parse_args()
    t = time.perf_counter()
    models.ensure_driving_model()
    print(f"driving model ready in {time.perf_counter() - t:.1f} s (cached after the first run)")
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        engine = init_db(f"sqlite:///{Path(tmp) / 'bench.sqlite'}")
        click = bench_clicks(_session(engine, "BENCH-P", "pecan"), args.runs, rng)
        query = bench_queries(_session(engine, "BENCH-A", "aprel"), args.runs, rng)
        engine.dispose()
    print(f"medians over {args.runs} runs (min–max); machine shared with other jobs, timings noisy")
    for name, values in {**click, **query}.items():
        print(f"  {name:34s} {statistics.median(values) * 1000:7.0f} ms   ({min(values) * 1000:.0f}–{max(values) * 1000:.0f})")
    if args.browser:
        shown, drawn = bench_browser(min(args.runs, 10))
        print(f"  {'browser: square → page run done':34s} {drawn * 1000:7.0f} ms   (the 8 corner clips; once)")
        print(f"  {'browser: click → result on screen':34s} {statistics.median(shown) * 1000:7.0f} ms   "
              f"({min(shown) * 1000:.0f}–{max(shown) * 1000:.0f}, {len(shown)} clicks)")
        print("    per click, in order (s): " + " ".join(f"{x:.2f}" for x in shown))  # which click an outlier was
    print(f"load average (1 min) at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    ok_click = statistics.median(click["total"]) <= 1.5
    ok_query = statistics.median(query["next query"]) <= 1.0
    print(f"click → result ≤ 1.5 s: {'yes' if ok_click else 'NO'};  next query ≤ 1 s: {'yes' if ok_query else 'NO'}")


if __name__ == "__main__":
    main()
