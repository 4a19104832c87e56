"""Score one trained model on the full trajectory set Ξ with the five metrics of SPEC §3.

Ground truth: the data set's task id is the true task; the *measured* style is the true style for
monotonicity and disentanglement; inconsistency pairs trajectories by their *commanded* style (the
grid point they were generated from) in different tasks. Trajectory error is the MSE between each
trajectory and its reconstruction (encode, then decode in the model's own latent task), in the
data's units (driving: m²).

One extra, scale-free metric: `inconsistency_rel` = inconsistency / the mean latent distance over
all pairs of Ξ (1 for a collapsed space). Raw inconsistency depends on the latent scale, which differs between methods
(PECAN's space is [-1, 1]^d, SeGMA's and Joint VAE's latents are unbounded), so the ratio says how
much closer same-style pairs are than arbitrary pairs (1 = no better than chance).
"""

from __future__ import annotations

import numpy as np

from pecan.interface import StyleModel
from study.benchmark.envs import BenchmarkData

METRICS = (
    "task_accuracy", "trajectory_error", "inconsistency", "monotonicity", "disentanglement", "inconsistency_rel",
)


def reconstruct(model: StyleModel, trajectories: np.ndarray) -> np.ndarray:
    """Each trajectory encoded and decoded in its latent task (the model's own batch method if any)."""
    if hasattr(model, "reconstruct"):
        return np.asarray(model.reconstruct(trajectories))
    tasks = model.encode_tasks(trajectories)
    styles = model.encode_styles(trajectories)
    return np.stack([model.decode(z, task=int(t)) for z, t in zip(styles, tasks)])


def evaluate(model: StyleModel, data: BenchmarkData) -> dict[str, float]:
    """metric name -> value for `model` on every trajectory of `data`."""
    from pecan.metrics import disentanglement, inconsistency, monotonicity, task_accuracy, trajectory_error

    from scipy.spatial.distance import pdist

    x = data.trajectories
    latent_tasks = model.encode_tasks(x)
    styles = model.encode_styles(x)
    incons = inconsistency(styles, data.commanded, data.task_ids)
    spread = float(pdist(styles.reshape(len(x), -1)).mean())
    return {
        "task_accuracy": task_accuracy(latent_tasks, data.task_ids),
        "trajectory_error": trajectory_error(x, reconstruct(model, x)),
        "inconsistency": incons,
        "monotonicity": monotonicity(styles, data.measured),
        "disentanglement": disentanglement(styles, data.measured),
        "inconsistency_rel": incons / spread if spread > 0 else 1.0,  # collapsed space: chance
    }
