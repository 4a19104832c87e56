"""Speed of the robot-arm tasks: demo generation, style measurement, preview rendering, execution.

Budgets (issue 6): one demo well under 1 s (uncached; budget 1 s), one preview GIF (320x240,
12 frames, TinyRenderer) <= 3 s. Also reports the one-off scene build, measure_style, the
simulated backend's execute() and building one participant's data set. Prints medians (and max)
over several runs; exit status 1 when a budget is exceeded.

    .venv/bin/python benchmarks/speed/bench_robot.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from study.envs import robot as R  # noqa: E402

DEMO_BUDGET_S = 1.0
PREVIEW_BUDGET_S = 3.0


def _times(fn: Callable[[], object], repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _report(name: str, times: list[float], budget: float | None = None) -> bool:
    med = statistics.median(times)
    ok = budget is None or med <= budget
    limit = f"  budget {budget * 1000:.0f} ms {'ok' if ok else 'EXCEEDED'}" if budget else ""
    print(f"{name:<40} median {med * 1000:8.1f} ms  max {max(times) * 1000:8.1f} ms  (n={len(times)}){limit}")
    return ok


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    n = max(1, args.repeats)

    from study.datasets.robot import build_robot_dataset
    from study.envs.robot_backend import SimulatedRobotBackend
    from study.envs.robot_scene import get_scene

    t0 = time.perf_counter()
    get_scene()
    print(f"{'scene build (once per process)':<40} {1000 * (time.perf_counter() - t0):8.1f} ms")

    ok = True
    lo, hi = R.style_range(R.TASKS[0])
    for task in R.TASKS:
        def demo(task: str = task) -> None:
            R._demo.cache_clear()  # measure planning, not the cache
            for style in (lo, (lo + hi) / 2, hi):
                R.generate_demo(task, style, seed=7)

        times = [t / 3 for t in _times(demo, n)]
        ok &= _report(f"generate_demo {task} (uncached)", times, DEMO_BUDGET_S)
    q = R.generate_demo("pour_coffee", 30.0)
    _report("measure_style (T=20, densified x4)", _times(lambda: R.measure_style(q, "pour_coffee"), n * 4))
    for task in R.TASKS:
        q = R.generate_demo(task, hi)
        ok &= _report(f"render_path gif 320x240 {task}", _times(lambda: R.render_path(q, task), n),
                      PREVIEW_BUDGET_S)
    backend = SimulatedRobotBackend()
    _report("SimulatedRobotBackend.execute (6 s sim)", _times(lambda: backend.execute(q, task), n))

    def dataset() -> None:
        R._demo.cache_clear()
        build_robot_dataset("BENCH")

    _report("build_robot_dataset (8 demos, uncached)", _times(dataset, n))
    print("all budgets met" if ok else "a budget was exceeded")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
