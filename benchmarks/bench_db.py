"""Attempt-write latency: milliseconds per `db.repository.record_attempt`, commit included.

The app promises that an attempt is committed before its result is shown, so this latency is
added to every click. Each run records N attempts (one outcome per task, an action key) into a
fresh SQLite file (WAL, synchronous=FULL) and reports the median; the figure printed is the
median over runs, with the 95th percentile over all writes. On a shared machine, read it as an
upper bound and compare runs made under similar load.

usage: python benchmarks/bench_db.py [--runs 5] [--n 200] [--url URL]
(--url: measure another database, e.g. a PostgreSQL server; its tables get test rows.)
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import uuid
from pathlib import Path

from db.repository import (
    OutcomeIn,
    add_target,
    ensure_study,
    record_attempt,
    register_participant,
    start_block,
)
from db.session import init_db


def one_run(url: str, n: int) -> list[float]:
    """Latencies (ms) of `n` attempts recorded one after another on a new target."""
    engine = init_db(url)
    ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"])
    reg = register_participant(engine, f"bench-{uuid.uuid4().hex[:8]}", "driving")
    block = start_block(engine, reg.session_id, "pecan", 0, "test")
    target = add_target(engine, block, 0, None, 70.0, 20.0, 15.0, 5.0, None, False)
    outcomes = [OutcomeIn(t, 71.0, 19.0, 1.4, None, True) for t in ("highway", "intersection")]
    times = []
    for i in range(n):
        start = time.perf_counter()
        record_attempt(engine, target, "click", True, latent=(0.1, -0.3), outcomes=outcomes,
                       style_error=1.4, success=True, decision_time_ms=900.0,
                       action_key=f"{reg.token}-{i}")
        times.append((time.perf_counter() - start) * 1000.0)
    engine.dispose()
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--n", type=int, default=200, help="attempts per run")
    parser.add_argument("--url", default=None, help="database URL (default: temp SQLite file)")
    args = parser.parse_args()
    medians, all_times = [], []
    for _ in range(args.runs):
        with tempfile.TemporaryDirectory() as tmp:
            url = args.url or f"sqlite:///{Path(tmp) / 'bench.sqlite'}"
            times = one_run(url, args.n)
        medians.append(statistics.median(times))
        all_times += times
    p95 = statistics.quantiles(all_times, n=20)[-1]
    backend = "sqlite" if args.url is None else args.url.split(":")[0]
    print(f"record_attempt on {backend}: median {statistics.median(medians):.2f} ms "
          f"(run medians {', '.join(f'{m:.2f}' for m in medians)}; p95 {p95:.2f} ms; "
          f"{args.runs} runs x {args.n} attempts)")


if __name__ == "__main__":
    main()
