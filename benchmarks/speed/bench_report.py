"""Wall time of the benchmark report on one core (issue 35 item 5: goal <= 20 s).

    .venv/bin/python benchmarks/speed/bench_report.py [--results results] [--repeats 3]

Runs `pecan-study report --benchmark RESULTS --out <a temporary folder>` `--repeats` times, each
in a fresh process pinned to one CPU (the first CPU this process may use), and prints each wall
time in seconds and their median beside the goal. The report caches its per-file statistics by
content hash (`analysis.benchmark_cache`), so the first run after a result file changed pays for
that file; later runs show the steady state. Exits 1 if the report fails.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

GOAL_S = 20.0


def _one_core() -> None:
    """Pin the child process to the first CPU this process may use."""
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", default="results", help="the folder of benchmark result files")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    if args.repeats < 1:
        raise SystemExit(f"--repeats must be >= 1; got {args.repeats}")
    if not Path(args.results).is_dir():
        raise SystemExit(f"--results {args.results!r} is not a folder")
    seconds = []
    for repeat in range(1, args.repeats + 1):
        with tempfile.TemporaryDirectory() as out:
            started = time.perf_counter()
            done = subprocess.run([sys.executable, "-c", "from study.cli import main; main()", "report", "--benchmark", args.results,
                                   "--out", out], preexec_fn=_one_core, capture_output=True, text=True)
            seconds.append(time.perf_counter() - started)
        if done.returncode != 0:
            print(done.stdout[-2000:], done.stderr[-2000:], sep="\n")
            raise SystemExit(f"pecan-study report failed (exit {done.returncode})")
        print(f"report: repeat {repeat}: {seconds[-1]:.1f} s (one core)", flush=True)
    median = statistics.median(seconds)
    print(f"report: median {median:.1f} s over {len(seconds)} (goal <= {GOAL_S:.0f} s on one core)")


if __name__ == "__main__":
    main()
