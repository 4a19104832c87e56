"""Why does one `pecan-measured` driving benchmark seed fail? (docs/decisions.md, "Why seed 119 fails")

Trains the model `run_job` trains for one seed (same selection, config and seed; optionally with
more restarts or the true task groups) and prints: the training set (commanded styles, labels),
the k-means task groups against the true tasks, every restart's loss and the winner's measured
term (loss − reconstruction − label term, over `measure_weight`: tolerance² units), the benchmark
metrics, and on the 9 × 9 decoded grid the share of points whose cross-task spread exceeds the
tolerance per style dimension, the mean intersection − highway difference, and the corners.

    SDL_VIDEODRIVER=offscreen PYTHONPATH=$PWD taskset -c 1 .venv/bin/python \
        benchmarks/experiments/diag_measured_seed.py --seed 119 [--restarts 4] [--known-groups]

About 30 s CPU per model with the default 2 restarts (one torch thread).
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import torch


def main() -> None:
    """Parse the arguments, train one model, print the diagnosis."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, required=True, help="benchmark seed (selection and training)")
    ap.add_argument("--restarts", type=int, default=None, help="n_restarts (default: the library default)")
    ap.add_argument("--known-groups", action="store_true", help="train with the true tasks as task_groups")
    args = ap.parse_args()
    torch.set_num_threads(1)  # as the benchmark's workers (runner.init_worker)

    from pecan import PecanConfig
    from pecan.clusters import ClusterStandardizer
    from pecan.decoded import latent_grid, measure_decoded
    from pecan.training import train_pecan
    from study.benchmark.envs import get_env
    from study.benchmark.evaluate import decode_batch, decoded_grid_points, evaluate, latent_task_of_true_task
    from study.benchmark.runner import training_selection
    from study.models.latent_box import latent_box

    env = get_env("driving")
    data = env.load()
    sel = training_selection(env, data, args.seed, 16)
    idx = sel.indices
    print("tasks", data.task_ids[idx].tolist())
    print("labels", sel.labels.tolist())
    print("commanded (km/h, ft)", np.round(data.commanded[idx]).astype(int).tolist())
    cfg = PecanConfig(n_tasks=data.n_tasks, style_dim=2)
    if args.restarts is not None:
        cfg = cfg.replace(n_restarts=args.restarts)
    extra = {"task_groups": data.task_ids[idx]} if args.known_groups else {}
    cpu = time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = train_pecan(data.trajectories[idx], sel.labels, cfg, args.seed, label_corners=data.label_corners,
                            method="pecan-measured", style_measure=env.style_measure(data, sel), **extra)
    info = model.info
    term = (info.final_loss - cfg.recon_weight * info.recon_loss - cfg.ce_weight * info.ce_loss) / cfg.measure_weight
    print(f"training CPU {time.process_time() - cpu:.1f} s; restart losses {info.restart_losses}; "
          f"winner {info.restart}; its measured term {term:.3f} tolerance^2; steps {info.steps}")
    feats = model.codec.features(data.trajectories[idx])
    groups = ClusterStandardizer.fit(feats, cfg.n_tasks, model.codec.std, args.seed).assign(feats)
    print("k-means groups", groups.tolist())
    metrics = evaluate(model, data, env, sel)
    print({k: round(v, 4) for k, v in metrics.items()})

    order = latent_task_of_true_task(model.encode_tasks(data.trajectories), data.task_ids, model.n_tasks)
    low, high = (np.asarray(b) for b in latent_box(model, data.trajectories[idx], sel.labels))
    grid = latent_grid(2, decoded_grid_points(2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        styles = measure_decoded(lambda u: decode_batch(model, low + (u + 1.0) / 2.0 * (high - low))[:, order],
                                 lambda s, k: env.measure(data, s, k), grid, data.n_tasks, 2)
    spread = np.ptp(styles, axis=1)
    tol = np.asarray(env.style_space.tolerance)
    print("share of grid points beyond tolerance: speed", round(float(np.mean(spread[:, 0] > tol[0])), 3),
          "gap", round(float(np.mean(spread[:, 1] > tol[1])), 3))
    print("median spread", np.round(np.median(spread, axis=0), 2), "p90", np.round(np.percentile(spread, 90, axis=0), 2))
    print("mean intersection - highway (km/h, ft)", np.round((styles[:, 1] - styles[:, 0]).mean(axis=0), 1))
    n = decoded_grid_points(2)  # the grid's last axis varies fastest
    corners = [0, n - 1, n * (n - 1), n * n - 1]
    for k in range(data.n_tasks):
        print(f"task {k} corners (-1,-1) (-1,1) (1,-1) (1,1):", np.round(styles[corners, k], 1).tolist())


if __name__ == "__main__":
    main()
