"""Which jobs does `group_space` change? Task groups in state units against feature units, per job.

    SDL_VIDEODRIVER=offscreen .venv/bin/python benchmarks/diag_group_space.py robot_arm,platforms

For every PECAN-family job (pecan, pecan-paper, ours-l, ours-x) of each named reference result
(`results/<name>.json`'s config, sweeps included), runs the job as the benchmark does
(`study.benchmark.runner.run_job`) up to the point where `train_pecan` fits its task groups, then
stops (no training). There it fits the groups both ways (`ClusterStandardizer.fit(...,
space="features")` and `space="states"`, same seed) and compares the training demos' groups and
the nearest-group assignment of the env's whole trajectory set. Prints per reference the counts of
(method, same training groups, same assignment) and each job that differs, with the share of its
demos whose state-unit group is their true task's majority (1.0 = the groups are the tasks).
docs/pecan.md, "Task groups", records the result: only robot-arm's jobs differ.
"""

from __future__ import annotations

import argparse
import warnings
from collections import Counter

import numpy as np
from _group_fits import group_fits


def compare(fit, feats, everything, tasks) -> tuple[bool, bool, float]:
    """(same training groups, same assignment of Ξ, share of demos whose state-unit group is their
    true task's majority group; 0 when two tasks share one group)."""
    by_features, in_states = fit("features"), fit("states")
    found = in_states.assign(feats)
    majority = {int(t): int(np.bincount(found[tasks == t]).argmax()) for t in np.unique(tasks)}
    distinct = len(set(majority.values())) == len(majority)  # two tasks in one group: not the tasks
    tasks_found = float(np.mean([found[i] == majority[int(t)] for i, t in enumerate(tasks)])) if distinct else 0.0
    return (np.array_equal(by_features.assign(feats), found),
            np.array_equal(by_features.assign(everything), in_states.assign(everything)), tasks_found)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("references", help="comma-separated result names, e.g. robot_arm,platforms_n_demos")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    for ref in args.references.split(","):
        counts: Counter = Counter()
        differ = []
        for job, out in group_fits(ref, compare):
            if out is None:
                continue  # the job fits no task groups
            same_groups, same_assignment, tasks_found = out
            counts[(job.method, same_groups, same_assignment)] += 1
            if not (same_groups and same_assignment):
                differ.append((job.method, job.run, job.n_demos, job.style_dim, round(tasks_found, 2)))
        print(ref, dict(counts), flush=True)
        for method, run, n_demos, style_dim, tasks_found in differ:
            print(f"   differs: {method} run {run} n_demos {n_demos} style_dim {style_dim}; "
                  f"state-unit groups are the tasks for {tasks_found:.2f} of the demos", flush=True)


if __name__ == "__main__":
    main()
