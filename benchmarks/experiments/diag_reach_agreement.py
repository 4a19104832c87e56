"""Why does decoded agreement fail on a held-out set? (docs/heldout.md, issue 32 item 2)

Made for the planar-reach family; any benchmark env with a style measure works (--env).

A measurement, not a tuning: it retrains exactly the held-out table's models (`run_job`'s
selection, method spec and seed; the library defaults) and prints per run what the table's one
number hides:

- the run's figures (task accuracy, decoded agreement and monotonicity), to check they reproduce
  the committed file's rows;
- training: chosen restart, final loss and its terms, every restart's loss, k-means separation
  ratio and label alignment, and the style input the model trained with (`style_normalization`; "auto" resolved it before `16cb2fd`);
- agreement at the grid corners (the labelled extremes), on its border and inside;
- on the decoded grid (the benchmark's: `decoded_grid_points`, mapped onto the latent box):
  per style dimension the share of points whose cross-task spread (max − min over tasks) is
  within the tolerance, the median spread over the tolerance, and the mean per-task offset from
  the across-task mean (a constant offset = the tasks' decoders disagree by a shift; zero offset
  with a large spread = they disagree in slope or shape); and the agreement the grid would have
  if only that dimension had to agree; per task the median distance of the decoded style from the
  linear map of the grid onto the demonstrated box (the ceiling), in tolerances;
- how far one label's codes lie apart across tasks (latent box widths), and each style's median
  error when Ξ is encoded, decoded in its latent task and measured again (tolerances).

    OMP_NUM_THREADS=1 PYTHONPATH=$PWD .venv/bin/python benchmarks/experiments/diag_reach_agreement.py \
        --env reach-3 --seeds 100,101,102,103,104 [--method pecan] [--json out.json]

About 5–15 s CPU per model (one torch thread).
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from typing import Any

import numpy as np


def diagnose(env_name: str, seed: int, method: str = "pecan") -> dict[str, Any]:
    """Train the held-out table's model for (env, seed, method) and measure it (module docstring)."""
    import torch

    from pecan.decoded import latent_grid, measure_decoded
    from pecan.methods import get_method, training_labels
    from study.benchmark.envs import available_envs
    from study.benchmark.evaluate import (
        decode_batch, decoded_grid_points, evaluate, latent_task_of_true_task, reconstruct,
    )
    from study.benchmark.runner import training_selection
    from study.models.latent_box import latent_box

    torch.set_num_threads(1)  # as the benchmark's workers (runner.init_worker)
    env = available_envs()[env_name]
    data = env.load()
    spec = get_method(method, "ours")
    sel = training_selection(env, data, seed, None, spec.selection)
    labels = training_labels(spec, sel.labels, data.task_ids[sel.indices])
    cpu = time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        measure = env.style_measure(data, sel) if spec.uses_measure else None
        model = spec(data.trajectories[sel.indices], labels, data.n_tasks, data.style_dim, seed, None,
                     data.label_corners, measure)
        metrics = evaluate(model, data, env, sel)
    info, cfg = model.info, model.config
    space = env.style_space
    tol = np.asarray(space.tolerance)
    order = latent_task_of_true_task(model.encode_tasks(data.trajectories), data.task_ids, model.n_tasks)
    low, high = (np.asarray(b) for b in latent_box(model, data.trajectories[sel.indices], sel.labels))
    grid = latent_grid(space.dim, decoded_grid_points(space.dim))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        styles = measure_decoded(lambda u: decode_batch(model, low + (u + 1.0) / 2.0 * (high - low))[:, order],
                                 lambda s, k: env.measure(data, s, k), grid, data.n_tasks, space.dim)
    # the labelled extremes' codes: how far apart one label's demos lie across tasks (box widths)
    idx = sel.indices
    codes = np.asarray(model.encode_styles(data.trajectories[idx]))
    width = np.where(high - low > 0, high - low, 1.0)
    label_gap = [np.ptp(codes[sel.labels == c], axis=0) / width for c in np.unique(sel.labels[sel.labels >= 0])]
    # can the decoder reproduce each style at all? measure(reconstruction of Ξ) against Ξ's measure
    recon = reconstruct(model, data.trajectories)
    remeasured = np.concatenate([env.measure(data, recon[data.task_ids == k], k) for k in range(data.n_tasks)])
    truth = np.concatenate([data.measured[data.task_ids == k] for k in range(data.n_tasks)])
    spread = np.ptp(styles, axis=1)  # (M, S)
    within = spread <= tol + 1e-9
    offset = styles - styles.mean(axis=1, keepdims=True)  # (M, tasks, S)
    agree = np.all(within, axis=1)
    ring = np.max(np.abs(grid), axis=1)  # 1 on the grid's border, 0 at its centre
    corner = np.all(np.isclose(np.abs(grid), 1.0), axis=1)
    lo, hi = np.asarray(space.low), np.asarray(space.high)
    linear = lo + (grid + 1.0) / 2.0 * (hi - lo)  # the ceiling: the box mapped linearly
    off_linear = np.abs(styles - linear[:, None, :]) / tol  # (M, tasks, S)
    return {
        "env": env_name, "seed": seed, "method": method, "cpu_s": round(time.process_time() - cpu, 1),
        "task_accuracy": metrics["task_accuracy"], "decoded_agreement": metrics["decoded_agreement"],
        "decoded_monotonicity": metrics["decoded_monotonicity"], "monotonicity": metrics["monotonicity"],
        "resolved_normalization": cfg.style_normalization, "separation": info.separation,
        "alignment": info.alignment, "final_loss": info.final_loss, "recon_loss": info.recon_loss,
        "ce_loss": info.ce_loss, "restart": info.restart, "restart_losses": list(info.restart_losses),
        "steps": info.steps,
        "dims": space.names,
        "agree_all": float(np.all(within, axis=1).mean()),
        "agree_dim": [float(within[:, k].mean()) for k in range(space.dim)],
        "spread_median_over_tol": [float(np.median(spread[:, k]) / tol[k]) for k in range(space.dim)],
        "task_offset_over_tol": [[float(offset[:, t, k].mean() / tol[k]) for k in range(space.dim)]
                                 for t in range(data.n_tasks)],
        "agree_corners": float(agree[corner].mean()),
        "agree_border": float(agree[np.isclose(ring, 1.0) & ~corner].mean()),
        "agree_inner": float(agree[ring < 1.0 - 1e-9].mean()),
        "task_off_linear_over_tol": [[float(np.median(off_linear[:, t, k])) for k in range(space.dim)]
                                     for t in range(data.n_tasks)],
        "label_code_gap_over_box": np.mean(label_gap, axis=0).tolist(),
        "recon_style_error_over_tol": np.nanmedian(np.abs(remeasured - truth), axis=0).__truediv__(tol).tolist(),
        "latent_box": [low.tolist(), high.tolist()],
    }


def main() -> None:
    """Parse the arguments, diagnose every seed, print one block per seed and a summary."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="reach-3", help="reach-3 or reach-2 (any benchmark env with a measure)")
    ap.add_argument("--seeds", default="100,101,102,103,104", help="comma-separated held-out seeds")
    ap.add_argument("--method", default="pecan", help="a profile-ours method (pecan, pecan-measured, ...)")
    ap.add_argument("--json", default=None, help="also write every run's figures to this JSON file")
    args = ap.parse_args()
    rows = []
    for seed in (int(s) for s in args.seeds.split(",") if s.strip()):
        r = diagnose(args.env, seed, args.method)
        rows.append(r)
        print(f"{r['env']} {r['method']} seed {seed}: task acc {r['task_accuracy']:.3f}, dec. agreement "
              f"{r['decoded_agreement']:.3f}, dec. monotonicity {r['decoded_monotonicity']:.3f}, "
              f"style input {r['resolved_normalization']}, separation {r['separation']:.2f}, "
              f"alignment {r['alignment']:.2f}, final loss {r['final_loss']:.4f} (recon {r['recon_loss']:.4f}, "
              f"ce {r['ce_loss']:.4f}), restart {r['restart']} of {np.round(r['restart_losses'], 4).tolist()}")
        print(f"    agreement at the grid's corners {r['agree_corners']:.3f}, on its border "
              f"{r['agree_border']:.3f}, inside {r['agree_inner']:.3f}; one label's codes across tasks "
              f"{np.round(r['label_code_gap_over_box'], 2).tolist()} box widths apart (per latent axis)")
        for k, name in enumerate(r["dims"]):
            offs = ", ".join(f"{o[k]:+.2f}" for o in r["task_offset_over_tol"])
            lin = ", ".join(f"{o[k]:.2f}" for o in r["task_off_linear_over_tol"])
            print(f"    {name}: within tolerance {r['agree_dim'][k]:.3f}, median spread "
                  f"{r['spread_median_over_tol'][k]:.2f} tol, mean task offsets ({offs}) tol, "
                  f"median |decoded - linear box map| per task ({lin}) tol, reconstruction of Ξ "
                  f"{r['recon_style_error_over_tol'][k]:.2f} tol")
        print(flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
