"""Where the driving study model's inconsistency comes from (issue #14's encoder target, 0.33).

    .venv/bin/python benchmarks/experiments/diag_study_inconsistency.py [--model data/models/driving_pecan.pt] [--grid 31]

Loads the study's driving model (`ensure_driving_model` makes it), encodes the whole 352-trajectory
driving set and prints (1) the encoder's inconsistency and monotonicity (`pecan.metrics`); (2) the
commanded styles whose two tasks' codes lie farthest apart, with both codes; (3) the same metrics
for the *measure-inverse* codes: each trajectory gets the point of a grid over [-1.2, 1.2]² whose
decode in the trajectory's own latent task measures closest to the trajectory's measured style
(in tolerance units). (3) is what an encoder that inverts this decoder through the environment's
measure would score: a floor for any encoder of this decoder, not a method (it needs the measure
at encoding time). docs/decisions.md, "inconsistency ≤ 0.33", records the figures.
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="data/models/driving_pecan.pt")
    parser.add_argument("--grid", type=int, default=31, help="grid points per latent axis")
    parser.add_argument("--worst", type=int, default=6, help="styles listed")
    args = parser.parse_args()
    from pecan.checkpoint import load_checkpoint
    from pecan.metrics import inconsistency, monotonicity
    from study.benchmark.envs import DrivingProvider

    model = load_checkpoint(args.model)
    provider = DrivingProvider()
    data = provider.load()
    z = model.encode_styles(data.trajectories)
    latent_task = model.encode_tasks(data.trajectories)
    print(f"encoder: inconsistency {inconsistency(z, data.commanded, data.task_ids):.3f} "
          f"monotonicity {monotonicity(z, data.measured):.3f}")

    _, style_id = np.unique(data.commanded, axis=0, return_inverse=True)
    rows = []
    for s in np.unique(style_id):
        a = np.flatnonzero((style_id == s) & (data.task_ids == 0))
        b = np.flatnonzero((style_id == s) & (data.task_ids == 1))
        if len(a) and len(b):
            gap = float(np.linalg.norm(z[a][:, None] - z[b][None], axis=2).mean())
            rows.append((gap, data.commanded[a[0]], z[a].mean(axis=0), z[b].mean(axis=0)))
    rows.sort(key=lambda r: -r[0])
    print("farthest styles (km/h, ft): distance, highway code, intersection code")
    for gap, style, za, zb in rows[: args.worst]:
        print(f"  {style.tolist()}: {gap:.3f}  {np.round(za, 2).tolist()}  {np.round(zb, 2).tolist()}")

    axis = np.linspace(-1.2, 1.2, args.grid)
    grid = np.array([(u, v) for u in axis for v in axis])
    decoded = model.decode(grid)  # (M, n_tasks, T, D)
    tol = np.asarray(provider.style_space.tolerance)
    inverse = np.zeros_like(z)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unmeasurable decodes are skipped (infinite distance)
        for task in range(data.n_tasks):
            rows_t = data.task_ids == task
            k = int(np.bincount(latent_task[rows_t], minlength=model.n_tasks).argmax())
            measured = provider.measure(data, decoded[:, k], task)  # (M, 2)
            dist = np.nansum(((data.measured[rows_t][:, None, :] - measured[None]) / tol) ** 2, axis=2)
            dist[:, np.isnan(measured).any(axis=1)] = np.inf
            inverse[rows_t] = grid[dist.argmin(axis=1)]
    print(f"measure-inverse codes ({args.grid}² grid): inconsistency "
          f"{inconsistency(inverse, data.commanded, data.task_ids):.3f} "
          f"monotonicity {monotonicity(inverse, data.measured):.3f}")


if __name__ == "__main__":
    main()
