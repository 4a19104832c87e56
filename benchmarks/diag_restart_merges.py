"""Where a restart's merged tasks come from: its start or its training (issue #15, platforms).

    SDL_VIDEODRIVER=offscreen .venv/bin/python benchmarks/diag_restart_merges.py --env platforms --seeds 0,1,2

For each training-set seed (the benchmark's selection of the env, library-default PECAN, one torch
thread), the first `n_restarts` restarts only (no extra ones): the latent task each demo's task
encoder picks (argmax, no noise) right after initialisation and after training. A restart "starts
merged" when two true tasks' majorities share one latent task at initialisation and "ends merged"
when, after training, two true tasks share a latent task. Prints one line per restart, then the
counts: how many restarts start merged, and how many of those and of the others end merged.
docs/pecan.md, "Where the extra restarts start", records the platforms figures.
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np


def shares_a_latent(latent: np.ndarray, tasks: np.ndarray, n_tasks: int, majority: bool) -> bool:
    """Whether two true tasks share a latent task: by their majorities (majority=True) or by any demo."""
    if majority:
        picks = [int(np.bincount(latent[tasks == t], minlength=n_tasks).argmax()) for t in range(n_tasks)]
        return len(set(picks)) < n_tasks
    used = [set(latent[tasks == t].tolist()) for t in range(n_tasks)]
    return any(used[a] & used[b] for a in range(n_tasks) for b in range(a + 1, n_tasks))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="platforms")
    parser.add_argument("--seeds", default="0,1,2,3,4")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    import torch

    import pecan.training as training
    from pecan import PecanConfig
    from pecan.codec import TrajectoryCodec
    from study.benchmark.envs import get_env
    from study.benchmark.runner import training_selection

    torch.set_num_threads(1)
    env = get_env(args.env)
    data = env.load()
    real = training.train_restarts
    counts = {"restarts": 0, "start merged": 0, "start merged, end merged": 0, "start apart, end merged": 0}
    for seed in (int(s) for s in args.seeds.split(",")):
        sel = training_selection(env, data, seed)
        demos, tasks = data.trajectories[sel.indices], data.task_ids[sel.indices]
        cfg = PecanConfig(n_tasks=data.n_tasks, style_dim=data.style_dim)
        x = torch.from_numpy(TrajectoryCodec.fit(demos, cfg.seq_len, cfg.representation, cfg.normalization)
                             .features(demos))
        seen: list[np.ndarray] = []

        def observed(seed_, n_restarts, max_steps, build, fit, score, *rest, **kwargs):
            def build_and_look(gen):
                net = build(gen)
                with torch.no_grad():
                    seen.append(net.task_logits(x).argmax(-1).numpy())
                return net

            def fit_and_look(net, gen, report):
                steps = fit(net, gen, report)
                with torch.no_grad():
                    seen.append(net.task_logits(x).argmax(-1).numpy())
                return steps

            # the first restarts only, each through `fit` (not side by side) so each can be watched
            kwargs.update(extra_restarts=0, build_extra=None, fit_together=None)
            return real(seed_, n_restarts, max_steps, build_and_look, fit_and_look, score, *rest, **kwargs)

        training.train_restarts = observed
        try:
            training.train_pecan(demos, sel.labels, cfg, seed, label_corners=data.label_corners)
        finally:
            training.train_restarts = real
        for r in range(len(seen) // 2):
            start = shares_a_latent(seen[2 * r], tasks, data.n_tasks, majority=True)
            end = shares_a_latent(seen[2 * r + 1], tasks, data.n_tasks, majority=False)
            counts["restarts"] += 1
            counts["start merged"] += start
            counts["start merged, end merged"] += start and end
            counts["start apart, end merged"] += (not start) and end
            print(f"seed {seed} restart {r}: latent tasks used at the start {len(np.unique(seen[2 * r]))}, "
                  f"starts merged {start}, ends merged {end}", flush=True)
    print(counts)


if __name__ == "__main__":
    main()
