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
import json
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

FAMILY = ("pecan", "pecan-paper", "ours-l", "ours-x")


class _Stop(Exception):
    """Raised in place of training once the groups are compared."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("references", help="comma-separated result names, e.g. robot_arm,platforms_n_demos")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    from unittest import mock

    import pecan.training as training
    from pecan.clusters import ClusterStandardizer
    from study.benchmark.envs import get_env
    from study.benchmark.runner import BenchmarkConfig, plan, run_job

    real_fit, real_codec_fit = ClusterStandardizer.fit, training.TrajectoryCodec.fit
    state: dict = {}

    def codec_fit(*a, **kw):
        state["codec"] = real_codec_fit(*a, **kw)
        return state["codec"]

    def compare(feats, k, std, seed, groups=None, space="states"):
        by_features = real_fit(feats, k, std, seed, groups, space="features")
        in_states = real_fit(feats, k, std, seed, groups, space="states")
        everything = state["codec"].features(state["trajectories"])
        demo_rows = ((feats[:, None, :] - everything[None]) ** 2).sum(-1).argmin(1)  # each demo in Ξ
        tasks, found = state["task_ids"][demo_rows], in_states.assign(feats)
        majority = {int(t): int(np.bincount(found[tasks == t]).argmax()) for t in np.unique(tasks)}
        distinct = len(set(majority.values())) == len(majority)  # two tasks in one group: not the tasks
        tasks_found = float(np.mean([found[i] == majority[int(t)] for i, t in enumerate(tasks)])) if distinct else 0.0
        state["out"] = (np.array_equal(by_features.assign(feats), found),
                        np.array_equal(by_features.assign(everything), in_states.assign(everything)), tasks_found)
        raise _Stop

    for ref in args.references.split(","):
        cfg = json.loads(Path(f"results/{ref}.json").read_text())["config"]
        provider = get_env(cfg["env"])
        data = provider.load()
        state.update(trajectories=data.trajectories, task_ids=np.asarray(data.task_ids))
        counts: Counter = Counter()
        differ = []
        with mock.patch.object(training.ClusterStandardizer, "fit", staticmethod(compare)), \
                mock.patch.object(training.TrajectoryCodec, "fit", staticmethod(codec_fit)):
            for job in plan(BenchmarkConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in cfg.items()})):
                if job.method not in FAMILY:
                    continue
                state.pop("out", None)
                try:
                    run_job(provider, job)
                except _Stop:
                    pass
                if "out" not in state:
                    continue  # the job fits no task groups
                same_groups, same_assignment, tasks_found = state["out"]
                counts[(job.method, same_groups, same_assignment)] += 1
                if not (same_groups and same_assignment):
                    differ.append((job.method, job.run, job.n_demos, job.style_dim, round(tasks_found, 2)))
        print(ref, dict(counts), flush=True)
        for method, run, n_demos, style_dim, tasks_found in differ:
            print(f"   differs: {method} run {run} n_demos {n_demos} style_dim {style_dim}; "
                  f"state-unit groups are the tasks for {tasks_found:.2f} of the demos", flush=True)


if __name__ == "__main__":
    main()
