"""Speed of the simulation benchmark: seconds per trained model per method, and the full comparison.

1. Per method: train on the benchmark's 16-demo driving training set for seeds 0..R-1 (one torch
   thread, this process) and score on the 352 trajectories; prints the median training and
   evaluation seconds (goal: each model ≤ 10 s on one core).
2. Full comparison (6 methods x 20 runs, --jobs 2; goal ≤ 15 min): with --full, runs it into a
   temporary file and times it; otherwise prints the wall time recorded in results/driving.json
   by the run that produced the committed reference result.

    .venv/bin/python benchmarks/speed/bench_simulation.py [--repeats 3] [--full]

The machine is shared: report medians and the load average printed alongside.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
METHODS = ("pecan", "ours-l", "ours-x", "segma", "jointvae-low", "jointvae-high")


def per_model(repeats: int) -> None:
    import torch

    from study.benchmark.envs import DrivingProvider
    from study.benchmark.runner import run_job, Job

    torch.set_num_threads(1)
    provider = DrivingProvider()
    print(f"{'method':<14} {'train s (median)':>17} {'eval s':>8}  (seeds 0..{repeats - 1})")
    for method in METHODS:
        train, ev = [], []
        for seed in range(repeats):
            res = run_job(provider, Job(method, seed, seed))
            if res.error:
                raise SystemExit(f"{method} seed {seed} failed: {res.error}")
            train.append(res.train_seconds)
            ev.append(res.eval_seconds)
        print(f"{method:<14} {statistics.median(train):>17.2f} {statistics.median(ev):>8.2f}")


def full_comparison(run: bool) -> None:
    if not run:
        side = ROOT / "results" / "driving.json"
        if not side.exists():
            print("no results/driving.json yet; run with --full to time the comparison")
            return
        data = json.loads(side.read_text())
        for call in data.get("wall_seconds_per_call", []):
            print(f"recorded full comparison: {call['n_trained']} models, --jobs {call['jobs']}: "
                  f"{call['seconds'] / 60:.1f} min")
        return
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [str(ROOT / ".venv" / "bin" / "pecan-study"), "benchmark", "--env", "driving",
               "--methods", ",".join(METHODS), "--runs", "20", "--jobs", "2",
               "--out", str(Path(tmp) / "driving.csv")]
        started = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=ROOT)
        print(f"full comparison (120 models, --jobs 2): {(time.perf_counter() - started) / 60:.1f} min")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--full", action="store_true", help="run and time the full comparison")
    args = parser.parse_args()
    print(f"load average: {os.getloadavg()}  (python {sys.version.split()[0]})")
    per_model(args.repeats)
    full_comparison(args.full)


if __name__ == "__main__":
    main()
