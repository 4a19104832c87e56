"""Speed of the driving data set and of rendering (issue 3 budgets).

* Data set: generating and measuring all 352 trajectories, budget <= 60 s on one core.
  Timed as CPU time (``os.times``: this process plus its ffmpeg children, i.e. what one core
  spends) and as wall time.
* Rendering: one clip of a typical trajectory (the full 44.8 s drive, 2x speed, 10 fps, 480x240),
  per task and format (GIF, MP4, WebM), budget <= 1 s.

Prints medians of several runs; on a shared machine the wall figures are noisy, the CPU figures
less so. Exit status 1 when a budget (on median CPU time) is exceeded.

    .venv/bin/python benchmarks/speed/bench_driving.py [--repeats 3] [--render-repeats 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")

from study.datasets.driving import build_driving_dataset  # noqa: E402
from study.envs.driving import TASKS, generate_trajectory, render_trajectory  # noqa: E402

DATASET_BUDGET_S = 60.0
RENDER_BUDGET_S = 1.0


def _cpu() -> float:
    """CPU seconds of this process and its finished children (ffmpeg encodes in a child)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _timed(fn) -> tuple[float, float]:
    """(wall, cpu) seconds of one call."""
    w, c = time.perf_counter(), _cpu()
    fn()
    return time.perf_counter() - w, _cpu() - c


def _median(runs: list[tuple[float, float]]) -> tuple[float, float]:
    return statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="data-set builds to time")
    parser.add_argument("--render-repeats", type=int, default=5, help="renders per task and format")
    args = parser.parse_args()
    ok = True

    runs = [_timed(lambda: build_driving_dataset(seed=0)) for _ in range(args.repeats)]
    wall, cpu = _median(runs)
    verdict = "ok" if cpu <= DATASET_BUDGET_S else "OVER BUDGET"
    ok &= cpu <= DATASET_BUDGET_S
    print(f"data set, 352 trajectories: median {cpu:.2f} s CPU, {wall:.2f} s wall "
          f"over {args.repeats} runs (budget {DATASET_BUDGET_S:.0f} s) {verdict}")

    for task in TASKS:
        states = generate_trajectory(task, 100.0, 20.0).states
        for fmt in ("gif", "mp4", "webm"):
            out: list[bytes] = []
            runs = [_timed(lambda: out.append(render_trajectory(states, task, 0.2, fmt)))
                    for _ in range(args.render_repeats)]
            wall, cpu = _median(runs)
            within = cpu <= RENDER_BUDGET_S
            ok &= within
            print(f"render {task:12s} {fmt:4s}: median {cpu:.3f} s CPU, {wall:.3f} s wall, "
                  f"{len(out[-1]) / 1024:.0f} KiB ({'ok' if within else 'over 1 s'})")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
