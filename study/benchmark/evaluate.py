"""Score one trained model on the full trajectory set Ξ: the encoder metrics of SPEC §3 and the
decoder-side metrics of what a participant meets (`pecan.decoded`).

Ground truth: the data set's task id is the true task; the *measured* style is the true style for
monotonicity and disentanglement; inconsistency pairs trajectories by their *commanded* style (the
grid point they were generated from) in different tasks. Trajectory error is the MSE between each
trajectory and its reconstruction (encode, then decode in the model's own latent task), in the
data's units (driving: m²).

Monotonicity comes twice: `monotonicity` as the paper defines it, on the raw ‖Δθ‖ in the data's
units (driving: km/h and ft added; `pecan.metrics.monotonicity_raw`), the primary column; and
ours, `monotonicity_scaled`, with each style dimension min-max scaled to [0, 1] before distances
(comparable across dimensions of different units; `pecan.metrics.monotonicity`). Files written
before this naming called the scaled one `monotonicity` and the paper's `monotonicity_raw`; the
readers rename them (`study.benchmark.store.upgrade_rows`).

One extra, scale-free metric: `inconsistency_rel` = inconsistency / the mean latent distance over
all pairs of Ξ (1 for a collapsed space). Raw inconsistency depends on the latent scale, which
differs between methods (PECAN's space is [-1, 1]^d, SeGMA's and Joint VAE's latents are
unbounded), so the ratio says how much closer same-style pairs are than arbitrary pairs.

Decoded metrics: the interface's [-1, 1]^d, on a regular grid (`decoded_grid_points`), is mapped
onto the box of the codes of the training set's labelled extremes (what the study app does,
`study.engine.resources.LoadedModel`), decoded in every latent task, matched to the true tasks
by the encoder's task assignment on Ξ (Hungarian), and measured with the environment's own
measure; tolerance and demonstrated range are the env's `StyleSpace`.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.optimize import linear_sum_assignment

from pecan.interface import StyleModel
from study.benchmark.envs import BenchmarkData, EnvProvider, Selection

ENCODER_METRICS = (
    "task_accuracy", "trajectory_error", "inconsistency", "monotonicity", "monotonicity_scaled",
    "disentanglement", "inconsistency_rel",
)
DECODED_METRICS = (
    "decoded_agreement", "decoded_monotonicity", "decoded_line_monotone", "decoded_coverage",
    "decoded_out_of_range", "decoded_missing",
)
METRICS = ENCODER_METRICS + DECODED_METRICS


def decoded_grid_points(style_dim: int) -> int:
    """Points per axis of the decoded grid: 9 in 1-D and 2-D (the 9 × 9 study grid), fewer in more
    dimensions so the grid holds at most ~729 points (never fewer than 3 per axis)."""
    return int(np.clip(np.floor(729 ** (1.0 / style_dim) + 1e-9), 3, 9)) if style_dim > 2 else 9


def reconstruct(model: StyleModel, trajectories: np.ndarray) -> np.ndarray:
    """Each trajectory encoded and decoded in its latent task (the model's own batch method if any)."""
    if hasattr(model, "reconstruct"):
        return np.asarray(model.reconstruct(trajectories))
    tasks = model.encode_tasks(trajectories)
    styles = model.encode_styles(trajectories)
    return np.stack([model.decode(z, task=int(t)) for z, t in zip(styles, tasks)])


def latent_task_of_true_task(latent_tasks: np.ndarray, true_tasks: np.ndarray, n_latent: int) -> np.ndarray:
    """(n_true,) latent task id for each true task: the one-to-one matching that agrees with the
    encoder's assignment on most trajectories (Hungarian on the confusion matrix)."""
    n_true = int(true_tasks.max()) + 1
    confusion = np.zeros((n_true, max(n_latent, n_true)))
    np.add.at(confusion, (true_tasks, latent_tasks), 1.0)
    rows, cols = linear_sum_assignment(confusion, maximize=True)
    out = np.empty(n_true, dtype=np.int64)
    out[rows] = cols
    return out


def decode_batch(model: StyleModel, z: np.ndarray) -> np.ndarray:
    """(M, d) latent styles -> (M, n_tasks, T, D): the model's batch decode where it has one
    (PECAN), else one point at a time (the StyleModel protocol decodes one z)."""
    from pecan import PecanModel

    if isinstance(model, PecanModel):
        return np.asarray(model.decode(z))
    return np.stack([np.asarray(model.decode(row)) for row in z])


def decoded_evaluation(model: StyleModel, data: BenchmarkData, provider: EnvProvider, selection: Selection,
                       latent_tasks: np.ndarray | None = None):
    """`pecan.decoded.DecodedMetrics` of `model` on the env's grid (see the module docstring), or
    None when the model's style dimension differs from the env's (sweeps: no style box to map)."""
    from pecan.decoded import decoded_metrics

    space = provider.style_space
    if model.style_dim != space.dim:
        return None
    if latent_tasks is None:
        latent_tasks = model.encode_tasks(data.trajectories)
    order = latent_task_of_true_task(np.asarray(latent_tasks), data.task_ids, model.n_tasks)
    # pick the encoder's latent tasks in true-task order (the model may have more latent tasks)
    from study.models.latent_box import latent_box  # the box the app maps the interface onto

    box = latent_box(model, data.trajectories[selection.indices], selection.labels)
    low, high = np.asarray(box[0]), np.asarray(box[1])

    def decode(u: np.ndarray) -> np.ndarray:
        return decode_batch(model, low + (u + 1.0) / 2.0 * (high - low))[:, order]

    return decoded_metrics(
        decode, lambda states, k: provider.measure(data, states, k), data.n_tasks,
        space.low, space.high, space.tolerance, style_dim=space.dim,
        points_per_dim=decoded_grid_points(space.dim),
    )


def evaluate(model: StyleModel, data: BenchmarkData, provider: EnvProvider | None = None,
             selection: Selection | None = None) -> dict[str, float]:
    """metric name -> value for `model` on every trajectory of `data`; the decoded metrics need the
    env (`provider`) and the training set (`selection`, for the latent box) and are NaN without them
    or when the model's style dimension differs from the env's."""
    from scipy.spatial.distance import pdist

    from pecan.metrics import (
        disentanglement, inconsistency, monotonicity, monotonicity_raw, task_accuracy, trajectory_error,
    )

    x = data.trajectories
    latent_tasks = model.encode_tasks(x)
    styles = model.encode_styles(x)
    incons = inconsistency(styles, data.commanded, data.task_ids)
    spread = float(pdist(styles.reshape(len(x), -1)).mean())
    out = {
        "task_accuracy": task_accuracy(latent_tasks, data.task_ids),
        "trajectory_error": trajectory_error(x, reconstruct(model, x)),
        "inconsistency": incons,
        "monotonicity": monotonicity_raw(styles, data.measured),  # the paper's definition
        "monotonicity_scaled": monotonicity(styles, data.measured),  # ours: dimensions min-max scaled
        "disentanglement": disentanglement(styles, data.measured),
        "inconsistency_rel": incons / spread if spread > 0 else 1.0,  # collapsed space: chance
    }
    decoded = None
    if provider is not None and selection is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # misses are counted in decoded_missing
            decoded = decoded_evaluation(model, data, provider, selection, latent_tasks)
    flat = decoded.flat() if decoded is not None else {}
    out.update({m: float(flat.get(m, float("nan"))) for m in DECODED_METRICS})
    return out
