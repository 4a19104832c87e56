"""Several app servers on one PostgreSQL under concurrent browser participants (issue 20).

Starts the layout of scripts/run_servers.py (a throwaway PostgreSQL, `--servers` app servers on
it, one shared model store) and `--participants` headless Chromium pages, alternately on each
server. Every participant consents and starts the PECAN square; then, in each of `--clicks`
rounds, all participants click at the same moment and each measures click → "Your click n" and
both clips (the highway and the intersection GIF) loaded on screen. Prints p50 / p95 / max with
the load average, and checks in the database that no attempt was lost or doubled (each
participant's attempts numbered 1..n exactly once). Target: p95 ≤ 2 s, lost/doubled = 0.

Real models by default (the driving PECAN model and its renderer: copy or point `--models-dir`
at a store holding driving_pecan.pt; data/driving_dataset.npz must exist or is built); `--fakes`
serves the tests' fakes (tests/study/fakes.py) to measure the servers and database alone.

How the end is seen (`--wait`): `events` (default) arms, before the click, a MutationObserver
and an image-load listener in the page that check the DOM's text and images only when something
changes, and report the frame after both clips are loaded; `poll` is the earlier instrument
(Playwright's locator wait plus a `wait_for_function` evaluated on every animation frame, each
evaluation reading `innerText`, which forces a style and layout pass). With 8 pages on 2 cores
the polling's own renderer work is part of what it measures; the figures of both are in
docs/deploy.md.

`--timing DIR` records every click's path (the servers' timestamps via $PECAN_STUDY_TIMING, each
page's websocket traffic, clip fetches and loads) and prints where the time goes; every run also
prints the CPU seconds per process group (servers, workers, Chromium, PostgreSQL, itself).

    .venv/bin/python benchmarks/speed/bench_multiserver.py [--servers 2] [--participants 8] [--clicks 5]
        [--workers 1] [--models-dir data/models] [--fakes] [--timing DIR]
"""

from __future__ import annotations

import argparse
import asyncio
import importlib.util
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")

from db import enrollment, study_sessions  # noqa: E402
from db.export import row_counts  # noqa: E402
from db.models import utcnow  # noqa: E402
from db.session import init_db  # noqa: E402
from study.protocols import load_protocol  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-gpu", "--disable-component-update",
        "--disable-sync", "--no-first-run"]
REFUSED: list[float] = []  # clicks whose clip the renderer refused (message shown instead)
TRACES: list[dict] = []  # with --timing: per click the browser's timeline (epoch ms)
# with --timing: every page records when its websocket sends and receives (epoch ms)
WS_SPY = """(() => { const W = window.WebSocket; window.__ws = [];
  const now = () => performance.timeOrigin + performance.now();
  window.WebSocket = function (...a) { const ws = new W(...a);
    ws.addEventListener('message', (e) => { window.__ws.push(['in', now(), e.data.size || e.data.byteLength || 0]); });
    const send = ws.send.bind(ws); ws.send = (d) => { window.__ws.push(['out', now(), d.byteLength || d.size || 0]); return send(d); };
    return ws; };
  window.WebSocket.prototype = W.prototype; Object.assign(window.WebSocket, W); })();"""
ARM = """(n) => { const now = () => performance.timeOrigin + performance.now(); window.__ws.length = 0;
  const tm = window.__tm = {click: now(), text: null, loads: []};
  const seen = () => document.body.innerText.includes('Your click ' + n);
  new MutationObserver((_, obs) => { if (tm.text === null && seen()) { tm.text = now(); obs.disconnect(); } })
    .observe(document.body, {childList: true, subtree: true, characterData: true});
  document.addEventListener('load', (e) => { const i = e.target;
    if (i.tagName === 'IMG' && i.src.includes('/media/')) tm.loads.push([i.src, now()]); }, true); }"""
COLLECT = """() => { const o = performance.timeOrigin; const tm = window.__tm;
  const res = performance.getEntriesByType('resource').filter(r => r.name.includes('/media/') && o + r.startTime >= tm.click)
    .map(r => [r.name, o + r.startTime, o + r.responseStart, o + r.responseEnd, r.transferSize]);
  const other = performance.getEntriesByType('resource').filter(r => !r.name.includes('/media/') && o + r.startTime >= tm.click)
    .map(r => [r.name, o + r.startTime, o + r.responseEnd]);
  return {...tm, done: performance.timeOrigin + performance.now(), res, other, ws: window.__ws.slice()}; }"""
# armed before click n: a promise (window.__shown) resolving, on the browser's clock (epoch ms), at
# the frame after "Your click n" is in the page and two clips outside Streamlit's stale elements
# are loaded (same=false: also not among the `before` srcs), or the renderer's refusal message is
# shown; checked only when the DOM changes or an image loads (textContent: no layout pass)
WATCH = """([n, before, same]) => { window.__shown = new Promise((resolve) => {
  const text = 'Your click ' + n;
  const ready = () => { const body = document.body.textContent;
    if (body.includes('could not be shown')) return true;
    if (!body.includes(text)) return false;
    const im = [...document.images].filter(i => i.src.includes('/media/') && !i.closest("[data-stale='true']")
                                             && (same || !before.includes(i.src)));
    return im.length >= 2 && im.every(i => i.complete && i.naturalWidth > 0); };
  let done = false;
  const check = () => { if (done || !ready()) return; done = true; obs.disconnect();
    document.removeEventListener('load', check, true);
    requestAnimationFrame(() => resolve(performance.timeOrigin + performance.now())); };
  const obs = new MutationObserver(check);
  obs.observe(document.body, {childList: true, subtree: true, characterData: true, attributes: true,
                              attributeFilter: ['data-stale', 'src']});
  document.addEventListener('load', check, true); }); }"""
WAITS = ("events", "poll")
FAKES = f"{ROOT / 'tests' / 'study' / 'fakes.py'}:app_resources"


def _servers_module():
    spec = importlib.util.spec_from_file_location("pecan_run_servers", ROOT / "scripts" / "run_servers.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _register(engine, n: int) -> dict[str, str]:
    """`n` driving participants, all PECAN first (orders alternate: a filler takes each APReL-first one)."""
    p = load_protocol("driving")
    enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    tokens = {}
    for i in range(n):
        code = f"BM{i:02d}"
        reg = enrollment.register_participant(engine, code, "driving", now=utcnow())
        if reg.condition_order[0] == "pecan":
            tokens[code] = reg.token
        enrollment.register_participant(engine, f"BX{i:02d}", "driving", now=utcnow())
    return tokens


def _square(page):
    """The square of the participant page (its browser-clock component's drawing area)."""
    return page.frame_locator("iframe[title*='browser_clock']").first.locator("rect[data-role='square']")


async def _start(page, url: str, token: str) -> None:
    await page.goto(f"{url}/?token={token}", timeout=180000)
    await page.get_by_text("I have read the information above").click(timeout=180000)
    await page.get_by_role("button", name="Continue").click(timeout=60000)
    await page.get_by_role("button", name="Start").click(timeout=60000)
    await _square(page).wait_for(timeout=180000)
    # the corners' clips (rendered on the server's first participant, cached after)
    await page.wait_for_function("[...document.images].filter(i => i.src.includes('/media/')).length >= 8 && "
                                 "[...document.images].every(i => i.complete)", timeout=300000)


async def _click(page, n: int, where: tuple[float, float], same_clips: bool, trace: str | None = None,
                 wait: str = "events") -> float:
    """Click n at `where` (fractions of the square from its top left): seconds from the click to
    both new clips on screen (seen by `wait`: "events" or "poll", see the module's docstring)."""
    square = _square(page)
    try:
        await square.scroll_into_view_if_needed(timeout=60000)
    except Exception:
        print(f"no square on {page.url}: {(await page.inner_text('body'))[:600]!r}", file=sys.stderr)
        raise
    box = await square.bounding_box()
    before = await page.evaluate("[...document.images].map(i => i.src)")
    if trace:
        await page.evaluate(ARM, n)
    if wait == "events":
        await page.evaluate(WATCH, [n, before, same_clips])
    t0 = time.perf_counter()
    fx, fy = where
    await page.mouse.click(box["x"] + fx * box["width"], box["y"] + fy * box["width"])
    if wait == "events":
        await asyncio.wait_for(page.evaluate("window.__shown"), timeout=300)
        return await _after_click(page, n, t0, trace)
    await page.get_by_text(f"Your click {n}").first.wait_for(timeout=300000)
    # two clips of this run: not in an element Streamlit marks stale (left from the last run);
    # same_clips=False also requires srcs not shown before the click (off: it never completed
    # with the real model, unexplained)
    await page.wait_for_function(
        "([before, same]) => { const im = [...document.images].filter(i => i.src.includes('/media/')"
        " && !i.closest(\"[data-stale='true']\") && (same || !before.includes(i.src)));"
        " return (im.length >= 2 && im.every(i => i.complete && i.naturalWidth > 0))"
        " || document.body.innerText.includes('could not be shown'); }",  # the renderer refused the states
        arg=[before, same_clips], timeout=300000)
    return await _after_click(page, n, t0, trace)


async def _after_click(page, n: int, t0: float, trace: str | None) -> float:
    """Seconds since `t0` (the click); with `trace` the page's timeline is kept; a refused clip is counted."""
    took = time.perf_counter() - t0
    if trace:
        TRACES.append(dict(await page.evaluate(COLLECT), who=trace, n=n, took=took))
    if "could not be shown" in await page.inner_text("body"):
        REFUSED.append(took)
    return took


def _where(engine, code: str, n: int, k: int, fakes: bool) -> tuple[float, float]:
    """Where click n of the k-th participant goes, so that it misses the target (which stays open).

    Real model: along the left edge (slow, close gap), far from the targets. Fakes (speed
    70 + 30·z₁ km/h, tolerance ±15): 30 km/h away from the target's speed."""
    fy = 0.3 + 0.05 * ((n + k) % 10)
    if not fakes:
        return (3 + (n + k) % 5) / 400.0, fy
    (target,) = _open_targets(engine, code)
    speed = target.style[0]
    z1 = ((speed + 30.0 if speed < 70.0 else speed - 30.0) - 70.0) / 30.0
    return (z1 + 1.0) / 2.0, fy


def _open_targets(engine, code: str) -> list:
    """The open targets of participant `code`'s session (`db.values.TargetState`)."""
    sid = next(s.id for s in study_sessions.list_sessions(engine) if s.code == code)
    state = study_sessions.load_session_state(engine, sid)
    return [t for b in state.blocks for t in b.targets if t.status == "open"]


def _target_open(engine, code: str) -> bool:
    return len(_open_targets(engine, code)) == 1


def _attempt_numbers(engine) -> dict[str, list[int]]:
    """Participant code -> the numbers of their attempts, in the order they were recorded."""
    out: dict[str, list[int]] = {}
    for s in study_sessions.list_sessions(engine):
        attempts = sorted((a for b in study_sessions.load_session_state(engine, s.id).blocks
                           for t in b.targets for a in t.attempts), key=lambda a: a.id)
        if attempts:
            out[s.code] = [a.number for a in attempts]
    return out


def cpu_by_group(pg_dir: str) -> dict[str, float]:
    """CPU seconds (user + system) used so far by this benchmark's processes, per group: the app
    servers' main processes, their worker processes, Chromium, PostgreSQL, the benchmark itself
    (Python and Playwright's driver)."""
    import psutil

    out = {"app servers": 0.0, "workers": 0.0, "chromium": 0.0, "postgres": 0.0, "benchmark": 0.0}
    me = psutil.Process()
    procs = [me, *me.children(recursive=True)]
    for p in psutil.process_iter(["cmdline"]):
        if pg_dir in " ".join(p.info["cmdline"] or ()):  # the postmaster, and its backends
            procs.append(p)
            try:
                procs.extend(p.children(recursive=True))
            except psutil.Error:
                pass
    seen = set()
    for p in procs:
        if p.pid in seen:
            continue
        seen.add(p.pid)
        try:
            cmd = " ".join(p.cmdline())
            t = p.cpu_times()
        except psutil.Error:
            continue
        if pg_dir in cmd or "postgres" in p.name():
            group = "postgres"
        elif "chrom" in cmd:
            group = "chromium"
        elif "spawn_main" in cmd:
            group = "workers"
        elif "streamlit" in cmd:
            group = "app servers"
            try:  # its main thread runs the event loop (websockets, HTTP); the others the scripts
                main_thread = next(th for th in p.threads() if th.id == p.pid)
                out["app servers: event loop"] = out.get("app servers: event loop", 0.0) + main_thread.user_time + main_thread.system_time
            except (psutil.Error, StopIteration):
                pass
        else:
            group = "benchmark"
        out[group] += t.user + t.system
    return out


def _med(xs: list[float]) -> str:
    xs = [x for x in xs if x is not None]
    if not xs:
        return "    –"
    return f"{statistics.median(xs):5.0f}" + (f" (p95 {statistics.quantiles(xs, n=20, method='inclusive')[18]:5.0f})"
                                              if len(xs) > 1 else "")


def breakdown(traces: list[dict], marks: list[dict]) -> list[str]:
    """Where a click's time goes (ms after the click, median and p95 over clicks): the browser's
    websocket send, the server's script run (start, engine click done, each clip's wait for a
    worker and its rendering, end), the first and last websocket message back, "Your click n" on
    screen, the clips' HTTP fetches and loads, and the benchmark seeing both."""
    rows: dict[str, list[float]] = {}

    def put(name: str, v: float | None) -> None:
        rows.setdefault(name, []).append(v)

    for tr in traces:
        c = tr["click"]
        mine = sorted((m for m in marks if m.get("who") == tr["who"] and m["t"] >= c - 5), key=lambda m: m["t"])
        start = next((m for m in mine if m["ev"] == "run_start"), None)
        end = next((m for m in mine if m["ev"] == "run_end" and start and m["t"] >= start["t"]), None)
        inside = [m for m in mine if start and end and start["t"] <= m["t"] <= end["t"]]
        out = next((t for d, t, _ in tr["ws"] if d == "out" and t >= c), None)
        ins = [t for d, t, _ in tr["ws"] if d == "in" and t >= c]
        put("1 websocket: click sent", out - c if out else None)
        put("2 server: script run starts", start["t"] - c if start else None)
        clicked = next((m for m in inside if m["ev"] == "clicked"), None)
        put("3 server: engine click recorded", clicked["t"] - c if clicked else None)
        renders = [m for m in inside if m["ev"] == "render"]
        put("4 server: worker render calls per run", float(len(renders)))
        for m in renders:
            put("4a   wait for a worker (each call)", m["queued_ms"])
            put("4b   rendering in the worker (each call)", m["run_ms"])
            put("4c   result back from the worker", m["back_ms"])
        clips = [m for m in inside if m["ev"] == "clip"]
        put("5 server: both clips in the page (st.image done)", clips[-1]["t"] - c if clips else None)
        put("6 server: script run ends", end["t"] - c if end else None)
        put("6a   CPU of the script run (its thread)", end.get("cpu_ms") if end else None)
        put("6b   ... of which up to the engine click recorded", clicked.get("cpu_ms") if clicked else None)
        put("7 browser: first websocket message back", ins[0] - c if ins else None)
        put("8 browser: 'Your click n' on screen", tr["text"] - c if tr["text"] else None)
        res = tr["res"][-2:]
        put("9 browser: clip fetches start (last of 2)", max(r[1] for r in res) - c if res else None)
        put("10 browser: clip bytes received (last of 2)", max(r[3] for r in res) - c if res else None)
        other = tr.get("other", [])
        put("9a   other fetches after the click (scripts, styles: count)", float(len(other)))
        put("9b   ... the last of them received", max(r[2] for r in other) - c if other else None)
        put("11 browser: last clip loaded (img load event)", max(t for _, t in tr["loads"]) - c if tr["loads"] else None)
        put("12 browser: last websocket message before done", max((t for t in ins if t <= tr["done"]), default=c) - c)
        put("13 benchmark: both clips seen", tr["took"] * 1000.0)
    def order(name: str) -> tuple[int, str]:  # "4a   ..." after "4 ...", before "5 ..."
        head = name.split()[0]
        return int(head.rstrip("abc")), head

    return [f"  {name:<52s} {_med(rows[name])}" for name in sorted(rows, key=order)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--servers", type=int, default=2)
    ap.add_argument("--participants", type=int, default=8)
    ap.add_argument("--clicks", type=int, default=5, help="rounds of simultaneous clicks")
    ap.add_argument("--workers", type=int, default=1, help="worker processes per server ($PECAN_STUDY_WORKERS)")
    ap.add_argument("--models-dir", default=str(ROOT / "data" / "models"),
                    help="a model store holding the driving model (copied to a temporary store)")
    ap.add_argument("--fakes", action="store_true", help="serve the tests' fake models instead of the real ones")
    ap.add_argument("--think", type=float, default=0.0, metavar="S",
                    help="seconds between every page showing the corners and the first round (default 0)")
    ap.add_argument("--wait", choices=WAITS, default="events",
                    help="how the end of a click is seen: in-page events (default) or the earlier polling")
    ap.add_argument("--timing", metavar="DIR", help="record the servers' and browsers' timestamps of every click "
                    "in DIR (server.jsonl, browser.json) and print where the time goes")
    args = ap.parse_args()
    from playwright.async_api import async_playwright

    rs = _servers_module()
    tmp = Path(tempfile.mkdtemp(prefix="pecan-bench-multi-"))
    store = tmp / "models"
    env = dict(os.environ, PECAN_STUDY_ADMIN_PASSWORD="bench-multiserver-pw", PECAN_STUDY_ADMIN_HASH_FILE=str(tmp / "h"),
               PECAN_STUDY_WORKERS=str(args.workers))
    timing_dir = Path(args.timing).resolve() if args.timing else None
    if timing_dir:
        timing_dir.mkdir(parents=True, exist_ok=True)
        (timing_dir / "server.jsonl").unlink(missing_ok=True)
        env["PECAN_STUDY_TIMING"] = str(timing_dir / "server.jsonl")
    if args.fakes:
        env["PECAN_STUDY_RESOURCES"] = FAKES
    else:
        src = Path(args.models_dir)
        if not (src / "driving_pecan.pt").is_file():
            print(f"no driving model in {src}: pass --models-dir, or --fakes", file=sys.stderr)
            return 2
        store.mkdir(parents=True)
        for name in ("driving_pecan.pt", "driving_pecan.json"):
            shutil.copy2(src / name, store / name)
    pg = rs.start_postgres()
    if not (os.environ.get("PECAN_STUDY_TOKEN_KEY") or os.environ.get("PECAN_STUDY_TOKEN_KEY_FILE")):
        env["PECAN_STUDY_TOKEN_KEY_FILE"] = os.environ["PECAN_STUDY_TOKEN_KEY_FILE"] = str(tmp / "token.key")
    servers = []
    try:
        engine = init_db(pg.url)
        tokens = _register(engine, args.participants)
        servers = [rs.start_server(rs.free_port(), pg.url, str(store), env, log=tmp / f"server{i}.log")
                   for i in range(args.servers)]
        for s in servers:
            s.wait(180)
        codes = sorted(tokens)
        home = {c: servers[i % len(servers)].url for i, c in enumerate(codes)}
        times: list[float] = []
        load_during: list[float] = []
        cpu_rounds: dict[str, list[float]] = {}  # CPU seconds per round by process group
        cpu_idle: dict[str, list[float]] = {}  # CPU seconds per second between rounds
        acked = {c: 0 for c in codes}  # clicks each page acknowledged

        async def run() -> None:
            async with async_playwright() as pw:
                browser = await pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
                pages = {}
                for c in codes:
                    ctx = await browser.new_context(viewport={"width": 1400, "height": 1000})
                    if timing_dir:
                        await ctx.add_init_script(WS_SPY)
                    pages[c] = await ctx.new_page()
                t0 = time.perf_counter()
                await asyncio.gather(*(_start(pages[c], home[c], tokens[c]) for c in codes))
                print(f"{len(codes)} participants at their first target in {time.perf_counter() - t0:.1f} s")
                await asyncio.sleep(args.think)  # the participants look at the corners' clips first
                for n in range(1, args.clicks + 1):
                    cpu_a, ta = cpu_by_group(str(pg.dir)), time.perf_counter()
                    await asyncio.sleep(1.0)
                    cpu0, t0 = cpu_by_group(str(pg.dir)), time.perf_counter()
                    for g in cpu0:  # between rounds: CPU seconds per second, with every page idle
                        cpu_idle.setdefault(g, []).append((cpu0[g] - cpu_a[g]) / (t0 - ta))
                    active = [c for c in codes if acked[c] == n - 1 and _target_open(engine, c)]  # a hit ends a target
                    took = await asyncio.gather(*(_click(pages[c], n, _where(engine, c, n, k, args.fakes), True,
                                                       tokens[c][:12] if timing_dir else None, args.wait)
                                               for k, c in enumerate(active)))
                    for c in active:
                        acked[c] = n
                    load_during.append(os.getloadavg()[0])
                    cpu1 = cpu_by_group(str(pg.dir))
                    for g in cpu1:
                        cpu_rounds.setdefault(g, []).append(cpu1[g] - cpu0[g])
                    times.extend(took)
                    print(f"round {n}: slowest {max(took):.2f} s, median {statistics.median(took):.2f} s", flush=True)
                await browser.close()

        load_before = os.getloadavg()
        asyncio.run(run())
        numbers = _attempt_numbers(engine)
        total = row_counts(engine)["attempts"]
        engine.dispose()
    finally:
        for s in servers:
            s.kill()
        pg.stop()
        shutil.rmtree(tmp, ignore_errors=True)
    # every acknowledged click is in the db exactly once, numbered 1..n, and nothing else is
    lost = sum(len(set(range(1, acked[c] + 1)) - set(numbers.get(c, []))) for c in codes)
    doubled = sum(len(v) - len(set(v)) for v in numbers.values())
    wrong = [c for c in codes if numbers.get(c, []) != list(range(1, acked[c] + 1))]
    ended = [c for c in codes if acked[c] < args.clicks]
    q = statistics.quantiles(times, n=20, method="inclusive")
    print(f"{args.servers} servers × {args.workers} worker(s), {len(codes)} participants × {args.clicks} simultaneous "
          f"clicks ({'fake' if args.fakes else 'real'} models, end seen by {args.wait}), {len(times)} clicks:")
    print(f"  click → both clips on screen: p50 {statistics.median(times):.2f} s, p95 {q[18]:.2f} s, max {max(times):.2f} s")
    print(f"  clicks whose clip the renderer refused (a message instead of the GIF): {len(REFUSED)}")
    print(f"  attempts in the db: {total} (acknowledged {sum(acked.values())}); lost {lost}, doubled {doubled}, "
          f"wrong sequence: {wrong or 'none'}; targets reached early: {ended or 'none'}")
    print(f"  load average (1 min) before {load_before[0]:.2f}, during the rounds {min(load_during):.2f}–{max(load_during):.2f}; "
          f"{os.cpu_count()} CPUs")
    print("  CPU seconds per round of simultaneous clicks (median over rounds): "
          + ", ".join(f"{g} {statistics.median(v):.2f}" for g, v in cpu_rounds.items())
          + f"; total {statistics.median([sum(x) for x in zip(*cpu_rounds.values())]):.2f}")
    print("  CPU use between rounds, every page idle (CPU s per s): "
          + ", ".join(f"{g} {statistics.median(v):.2f}" for g, v in cpu_idle.items()))
    print("  ... Chromium's in the second before each round: "
          + ", ".join(f"round {i + 1} {v:.2f}" for i, v in enumerate(cpu_idle.get("chromium", []))))
    if timing_dir:
        import json

        (timing_dir / "browser.json").write_text(json.dumps(TRACES))
        marks = [json.loads(line) for line in (timing_dir / "server.jsonl").read_text().splitlines() if line.strip()]
        print("  where the time goes (ms after the click; median, p95 over clicks):")
        print("\n".join(breakdown(TRACES, marks)))
    ok = q[18] <= 2.0 and lost == 0 and doubled == 0 and not wrong
    print(f"p95 ≤ 2 s and nothing lost or doubled: {'yes' if ok else 'NO'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
