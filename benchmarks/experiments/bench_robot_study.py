"""The robot study's PECAN as the console prepares it, graded on its slider, per participant.

    .venv/bin/python benchmarks/experiments/bench_robot_study.py [--participants P01,P02] [--kmeans] [--method pecan]

For each participant: `build_robot_dataset(code)`, then `study.models.training.train_robot_method`
(seeds 0, 1, ... until the task encoder separates the three tasks, at most 4; else the best
decoder-based task map), then the decoded figures the console shows (17 slider positions, 2 cm):
agreement, out of range, decoded monotonicity per task, the seed used, and the CPU / wall seconds
of the whole preparation. `--kmeans` trains PECAN with the unsupervised k-means task groups instead
of the demos' recorded tasks (the preparation before issue 14's P03 fix). P01 is the participant
settings were looked at on; P02-P06 are held out (docs/robot.md). Say the load average beside
the timings: the machine is shared.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", default="P01,P02,P03,P04,P05,P06")
    parser.add_argument("--kmeans", action="store_true", help="k-means task groups (the old preparation)")
    parser.add_argument("--method", default="pecan", choices=("pecan", "segma"))
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    from study.datasets.robot import build_robot_dataset
    from study.models.training import robot_trainers, train_robot_method

    for code in args.participants.split(","):
        ds = build_robot_dataset(code)
        cpu, wall = time.process_time(), time.perf_counter()
        train = robot_trainers(ds, known_tasks=not args.kmeans)[args.method]
        _, _, used, err, _, q = train_robot_method(ds, train)
        print(f"{code} {args.method}{' kmeans' if args.kmeans else ''}: agreement {q.agreement:.2f} "
              f"out_of_range {q.out_of_range:.2f} monotonicity "
              f"{', '.join(f'{m:.2f}' for m in q.monotonicity)} seed {used} recon_mse {err:.4f} "
              f"cpu {time.process_time() - cpu:.0f} s wall {time.perf_counter() - wall:.0f} s "
              f"load {os.getloadavg()[0]:.1f}", flush=True)


if __name__ == "__main__":
    main()
