"""Latency of one participant action: the database write alone, and a click through the engine.

- `record_attempt`: milliseconds per `db.recording.record_attempt` (one outcome per task, an
  action key), commit included. The app promises that an attempt is committed before its result
  is shown, so this latency is added to every click.
- `click`: one driving click through `study.engine.SessionEngine` and SQLite, rendering excluded:
  `eng.click(z)` (duplicate check, step, decode with the real driving PECAN for both tasks,
  highway-env measure, scoring, the committed write that also closes the target) followed by the
  `eng.step()` the page draws next. Issue 18's budget: median <= 15 ms.
- `step check`: the same clicks carrying the target they were made on (`target_id=`, what the app's
  pages send, issue 19 D1) against clicks without it, runs interleaved; issue 19's budget: the
  check adds <= 2 ms per action.

Each run uses a fresh SQLite file (WAL, synchronous=FULL) and reports the median; the figure
printed is the median over runs, with the 95th percentile over all actions. On a shared machine,
read it as an upper bound and compare runs made under similar load (or side by side).

usage: python benchmarks/speed/bench_db.py [--runs 5] [--n 200] [--clicks 30] [--url URL] [--no-engine]
(--url: measure another database, e.g. a PostgreSQL server; its tables get test rows.)
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np

from db.clock import utcnow
from db.enrollment import ensure_study, register_participant
from db.recording import add_target, record_attempt, start_block
from db.session import init_db
from db.values import Attempt, NewTarget, Outcome


_now = utcnow


def one_run(url: str, n: int) -> list[float]:
    """Latencies (ms) of `n` attempts recorded one after another on a new target."""
    engine = init_db(url)
    ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"], now=_now())
    reg = register_participant(engine, f"bench-{uuid.uuid4().hex[:8]}", "driving", now=_now())
    block = start_block(engine, reg.session_id, "pecan", 0, "test", now=_now())
    target = add_target(engine, block, NewTarget(index=0, task=None, style=(70.0, 20.0), tolerance=(15.0, 5.0),
                                                 limit=None, preview_allowed=False), now=_now())
    outcomes = tuple(Outcome(task=t, style=(71.0, 19.0), error=1.4, within=True) for t in ("highway", "intersection"))
    times = []
    for i in range(n):
        start = time.perf_counter()
        record_attempt(engine, target, Attempt(kind="click", is_real=True, latent=(0.1, -0.3), outcomes=outcomes,
                                               style_error=1.4, success=False, decision_time_ms=900.0,
                                               action_key=f"{reg.token}-{i}"), now=_now())
        times.append((time.perf_counter() - start) * 1000.0)
    engine.dispose()
    return times


def click_run(url: str, resources, n: int, seed: int, carry_target: bool = True) -> list[float]:
    """Latencies (ms) of `n` driving clicks (click + the next step) through the session engine;
    `carry_target`: each click names the target it was made on (the app's step check)."""
    from study.engine import SessionEngine
    from study.protocols import load_protocol

    protocol = load_protocol("driving")
    engine = init_db(url)
    ensure_study(engine, protocol.id, protocol.title, list(protocol.conditions), now=_now())
    reg = register_participant(engine, f"bench-{uuid.uuid4().hex[:8]}", protocol.id, now=_now())
    eng = SessionEngine.open(engine, reg.token, resources=resources)
    eng.accept_consent()
    eng.finish_instructions()
    rng = np.random.default_rng(seed)
    times = []
    for i in range(n):
        step = eng.step()
        if step.kind != "target" or step.target.interface != "square":
            break  # the PECAN block is over
        z = rng.uniform(-1.0, 1.0, 2)
        start = time.perf_counter()
        if carry_target:
            eng.click(z, action_key=f"{reg.token}-{i}", target_id=step.target.target_id)
        else:
            eng.click(z, action_key=f"{reg.token}-{i}")
        eng.step()
        times.append((time.perf_counter() - start) * 1000.0)
    engine.dispose()
    return times


def _report(name: str, medians: list[float], all_times: list[float], detail: str) -> None:
    p95 = statistics.quantiles(all_times, n=20)[-1]
    print(f"{name}: median {statistics.median(medians):.2f} ms "
          f"(run medians {', '.join(f'{m:.2f}' for m in medians)}; p95 {p95:.2f} ms; {detail})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--n", type=int, default=200, help="attempts per record_attempt run")
    parser.add_argument("--clicks", type=int, default=30, help="clicks per engine run (at most one PECAN block)")
    parser.add_argument("--url", default=None, help="database URL (default: temp SQLite file)")
    parser.add_argument("--no-engine", action="store_true", help="only the record_attempt latency")
    args = parser.parse_args()
    backend = "sqlite" if args.url is None else args.url.split(":")[0]
    medians, all_times = [], []
    for _ in range(args.runs):
        with tempfile.TemporaryDirectory() as tmp:
            times = one_run(args.url or f"sqlite:///{Path(tmp) / 'bench.sqlite'}", args.n)
        medians.append(statistics.median(times))
        all_times += times
    _report(f"record_attempt on {backend}", medians, all_times, f"{args.runs} runs x {args.n} attempts")
    if args.no_engine:
        return
    from study.models import load_driving_resources

    resources = load_driving_resources()  # the cached driving PECAN (trained first if missing)
    runs: dict[bool, tuple[list[float], list[float]]] = {True: ([], []), False: ([], [])}
    for r in range(args.runs):
        for carry in (True, False):  # interleaved: both variants see the same machine load
            with tempfile.TemporaryDirectory() as tmp:
                times = click_run(args.url or f"sqlite:///{Path(tmp) / 'bench.sqlite'}", resources, args.clicks,
                                  seed=r, carry_target=carry)
            runs[carry][0].append(statistics.median(times))
            runs[carry][1].extend(times)
    _report(f"click through engine + {backend} (real driving PECAN, no rendering)", *runs[True],
            f"{args.runs} runs x up to {args.clicks} clicks, each carrying its target id")
    _report("  the same clicks without the target id", *runs[False], f"{args.runs} runs")
    added = statistics.median(runs[True][0]) - statistics.median(runs[False][0])
    print(f"step check (target id): adds {added:+.2f} ms per action (median of run medians; budget <= 2 ms)")


if __name__ == "__main__":
    main()
