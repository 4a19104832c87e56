"""Speed of PECAN's default against the paper's losses, and of the decoded metrics (issue #14).

    taskset -c 0 .venv/bin/python benchmarks/speed/bench_decoded.py [--repeats 3] [--robot P02] [--measure-every K]

Trains PECAN on the driving benchmark's 16-demo training set (seed 0) with the library default,
with the default plus the env's style measure (`pecan-measured`: the measured-style term) and with
`PAPER_LOSSES`, alternately (so machine load hits both alike), on one torch thread;
prints the median (and range) of the CPU and wall seconds of each over the repeats, the ratio,
the median time to decode one click in both tasks, and the median time of the decoded metrics on
the 9 × 9 interface grid (clip rendering excluded), with the machine's load average before and
after. Goals: training <= 5 s on one core, decoding <= 5 ms, decoded metrics <= 5 s.
`--measure-every K` times the measured variant with `PecanConfig.measure_every=K` (not the
default; fewer measured steps, other numbers).
With `--robot CODE`, it times instead one robot-study PECAN of that participant
(`study.models.training`'s config, one seed) without and with the robot's measured term.
Run it pinned to one core (`taskset -c 0`) on a quiet machine: CPU seconds rise under load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import warnings

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--robot", default=None, help="time a robot participant's PECAN instead (e.g. P02)")
    parser.add_argument("--measure-every", type=int, default=1, help="measure_every of the measured variant")
    args = parser.parse_args()
    print("load average before: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    warnings.simplefilter("ignore")
    if args.robot:
        robot(args.robot, args.repeats)
        print("load average after: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
        return
    from pecan import PecanConfig, train_pecan
    from pecan.config import PAPER_LOSSES
    from study.benchmark.envs import get_env
    from study.benchmark.evaluate import decoded_evaluation

    env = get_env("driving")
    data = env.load()
    sel = env.select(data, 0, 4, "extremes")
    x = data.trajectories[sel.indices]
    measure = env.style_measure(data, sel)
    times: dict[str, list[tuple[float, float]]] = {"default": [], "measured": [], "paper": []}
    model = None
    for _ in range(args.repeats):
        for name, over in (("default", {}), ("measured", {"measure_every": args.measure_every}),
                           ("paper", PAPER_LOSSES)):
            cpu, wall = time.process_time(), time.perf_counter()
            trained = train_pecan(x, sel.labels, PecanConfig(n_tasks=2, style_dim=2, **over), 0,
                                  label_corners=data.label_corners,
                                  style_measure=measure if name == "measured" else None)
            times[name].append((time.process_time() - cpu, time.perf_counter() - wall))
            model = trained if name == "default" else model
    for name, rows in times.items():
        print(f"train {name:8s} {_summary(rows)}")
    for name in ("default", "measured"):
        ratio = statistics.median(r[0] for r in times[name]) / statistics.median(r[0] for r in times["paper"])
        print(f"ratio {name} / paper (cpu): {ratio:.2f}")
    zs = np.random.default_rng(0).uniform(-1, 1, (200, 2))
    started = time.perf_counter()
    for z in zs:
        model.decode(z)
    print(f"decode one click in every task: {(time.perf_counter() - started) / len(zs) * 1000:.3f} ms")
    runs = []
    for _ in range(args.repeats):
        started = time.perf_counter()
        decoded_evaluation(model, data, env, sel)
        runs.append(time.perf_counter() - started)
    print(f"decoded metrics, 9 x 9 grid: median {statistics.median(runs):.2f} s")
    print("load average after: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))


def _summary(rows: list[tuple[float, float]]) -> str:
    """'cpu <median> s (<min>-<max>)  wall <median> s (<min>-<max>)' of (cpu, wall) seconds."""
    parts = []
    for k, label in ((0, "cpu"), (1, "wall")):
        vals = [r[k] for r in rows]
        parts.append(f"{label} {statistics.median(vals):.2f} s ({min(vals):.2f}-{max(vals):.2f})")
    return "  ".join(parts)


def robot(code: str, repeats: int) -> None:
    """CPU and wall seconds of participant `code`'s robot PECAN without and with the measured term."""
    from pecan import train_pecan
    from study.datasets.robot import LABEL_CORNERS, build_robot_dataset
    from study.envs.robot_style_torch import robot_style_measure
    from study.models.config import robot_study_config

    ds = build_robot_dataset(code)
    x, ids = np.asarray(ds.trajectories), np.asarray(ds.task_ids)
    measure = robot_style_measure([ds.tasks[i] for i in ids])
    times: dict[str, list[tuple[float, float]]] = {"default": [], "measured": []}
    for _ in range(repeats):
        for name in times:
            cpu, wall = time.process_time(), time.perf_counter()
            train_pecan(x, np.asarray(ds.labels), robot_study_config(len(ds.tasks)), 0, label_corners=LABEL_CORNERS,
                        style_measure=measure if name == "measured" else None)
            times[name].append((time.process_time() - cpu, time.perf_counter() - wall))
    for name, rows in times.items():
        print(f"robot {code} train {name:8s} {_summary(rows)}")


if __name__ == "__main__":
    main()
