"""Reference rows beside every benchmark table: what a trivial answer scores, and the ceiling.

- "ref: random latent": each trajectory gets a uniform random code in [-1, 1]^d and a random
  task; each decoded (point, task) a random demonstration's style (the floor of no structure).
- "ref: corner latent": each trajectory sits at the corner of its style quadrant (the sign of its
  style, centred on the demonstrated range), with its true task; each decoded point gets its
  quadrant's extreme style in every task (a space that knows only the labelled extremes).
- "ref: true style": the code is the style itself scaled to [-1, 1]^d, with the true task; each
  decoded point the style its position maps to linearly (a perfect canonical space: the ceiling).

Trajectory error has no reference (nothing is decoded from data). The random reference is drawn
from `numpy.random.default_rng(seed + run)`, one draw per run, so its mean ± SE is comparable with
the methods' (same number of runs).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.spatial.distance import pdist

from pecan.decoded import decoded_metrics_from_styles, latent_grid, reference_styles
from pecan.metrics import disentanglement, inconsistency, monotonicity, monotonicity_raw, task_accuracy
from study.benchmark.envs import BenchmarkData, EnvProvider
from study.benchmark.evaluate import DECODED_METRICS, decoded_grid_points

REFERENCES = ("ref: random latent", "ref: corner latent", "ref: true style")


def _scaled(styles: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    return 2.0 * (styles - low) / (high - low) - 1.0


def reference_codes(kind: str, data: BenchmarkData, low: np.ndarray, high: np.ndarray,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(latent tasks (N,), codes (N, d)) of a reference latent (see the module docstring)."""
    n, d = data.measured.shape
    if kind == REFERENCES[0]:
        return rng.integers(0, data.n_tasks, size=n), rng.uniform(-1.0, 1.0, size=(n, d))
    scaled = _scaled(data.measured, low, high)
    if kind == REFERENCES[1]:
        return data.task_ids.copy(), np.where(scaled >= 0, 1.0, -1.0)
    if kind == REFERENCES[2]:
        return data.task_ids.copy(), scaled
    raise ValueError(f"unknown reference {kind!r}; valid: {', '.join(REFERENCES)}")


def reference_metrics(kind: str, data: BenchmarkData, provider: EnvProvider, seed: int) -> dict[str, float]:
    """metric -> value of one reference (one draw for the random one)."""
    space = provider.style_space
    low, high = np.asarray(space.low, float), np.asarray(space.high, float)
    rng = np.random.default_rng(seed)
    tasks, z = reference_codes(kind, data, low, high, rng)
    incons = inconsistency(z, data.commanded, data.task_ids)
    spread = float(pdist(z).mean())
    out = {
        "task_accuracy": task_accuracy(tasks, data.task_ids),
        "inconsistency": incons,
        "monotonicity": monotonicity_raw(z, data.measured),  # the paper's definition
        "monotonicity_scaled": monotonicity(z, data.measured),  # ours
        "disentanglement": disentanglement(z, data.measured),
        "inconsistency_rel": incons / spread if spread > 0 else 1.0,
    }
    grid = latent_grid(space.dim, decoded_grid_points(space.dim))
    decoded_kind = {REFERENCES[0]: "random", REFERENCES[1]: "corner", REFERENCES[2]: "ceiling"}[kind]
    styles = reference_styles(decoded_kind, grid, low, high, data.n_tasks, data.measured, rng)
    flat = decoded_metrics_from_styles(grid, styles, low, high, space.tolerance).flat()
    out.update({m: flat[m] for m in DECODED_METRICS})
    return out


def reference_rows(provider: EnvProvider, runs: int, base_seed: int = 0) -> pd.DataFrame:
    """Long-format rows (env, method, run, seed, metric, value) of the three references, `runs`
    draws each (the deterministic ones repeat)."""
    data = provider.load()
    rows = []
    for kind in REFERENCES:
        for run in range(runs):
            seed = base_seed + run
            for metric, value in reference_metrics(kind, data, provider, seed).items():
                rows.append({"env": data.env, "method": kind, "run": run, "seed": seed,
                             "metric": metric, "value": float(value)})
    return pd.DataFrame(rows)
