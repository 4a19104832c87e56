"""The five simulation-benchmark metrics of SPEC §3, as functions of arrays (the decoder-side
metrics, of what a participant meets, are in `pecan.decoded` and re-exported here).

Call them on the full trajectory set Ξ (not only the training set). Matching of latent tasks to
true tasks and alignment of latent dimensions to style dimensions are done inside.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import pdist

from pecan.ranks import abs_spearman


def _vector(x: object, name: str) -> np.ndarray:
    arr = np.asarray(x)
    if arr.ndim != 1 or len(arr) == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array; got shape {arr.shape}")
    return arr


def _matrix(x: object, name: str, n: int | None = None) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"{name} must be a non-empty (N, d) array; got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} has {arr.shape[0]} rows; expected {n} (one per trajectory)")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def task_accuracy(latent_tasks: object, true_tasks: object) -> float:
    """Fraction of trajectories whose latent task maps to their true task, under the best
    one-to-one matching of latent task ids to true tasks (Hungarian algorithm on the confusion
    matrix). 1.0 = a perfect partition; everything in one latent task gives the largest task's
    share (1/|T| for balanced tasks). With more latent ids than true tasks (or fewer), the
    unmatched ids' trajectories count as wrong.
    """
    lat = _vector(latent_tasks, "latent_tasks")
    true = _vector(true_tasks, "true_tasks")
    if len(lat) != len(true):
        raise ValueError(f"latent_tasks has {len(lat)} entries, true_tasks {len(true)}")
    _, li = np.unique(lat, return_inverse=True)
    _, ti = np.unique(true, return_inverse=True)
    confusion = np.zeros((li.max() + 1, ti.max() + 1))
    np.add.at(confusion, (li, ti), 1.0)
    rows, cols = linear_sum_assignment(confusion, maximize=True)
    return float(confusion[rows, cols].sum() / len(lat))


def trajectory_error(trajs: object, recon: object) -> float:
    """Mean squared error between trajectories and their reconstructions, same shape (N, T, D)
    (the mean over trajectories of each one's MSE over steps and dimensions)."""
    a = np.asarray(trajs, dtype=np.float64)
    b = np.asarray(recon, dtype=np.float64)
    if a.shape != b.shape or a.size == 0:
        raise ValueError(f"trajs {a.shape} and recon {b.shape} must have the same non-empty shape")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("trajs or recon contain NaN or inf")
    return float(np.mean((a - b) ** 2))


def inconsistency(
    latent_styles: object, true_styles: object, true_tasks: object, atol: float = 0.0
) -> float:
    """Mean ‖z_i − z_j‖ over pairs (i, j) with the same true style and different true tasks.

    "Same style" means every style coordinate differs by at most `atol` (default 0: exactly equal
    rows). Pass the *commanded* styles (the grid a data set was generated from) as `true_styles`:
    measured styles of the same command differ slightly between tasks. Raises ValueError when no
    such pair exists.
    """
    z = _matrix(latent_styles, "latent_styles")
    theta = _matrix(true_styles, "true_styles", len(z))
    tasks = _vector(true_tasks, "true_tasks")
    if len(tasks) != len(z):
        raise ValueError(f"true_tasks has {len(tasks)} entries; expected {len(z)}")
    if not atol >= 0:
        raise ValueError(f"atol must be >= 0; got {atol}")
    if atol == 0:  # equal rows: compare one integer label per row, not (N, N, d) differences
        _, style_id = np.unique(theta, axis=0, return_inverse=True)
        same_style = style_id[:, None] == style_id[None, :]
    else:
        same_style = np.all(np.abs(theta[:, None, :] - theta[None, :, :]) <= atol, axis=2)
    pairs = np.triu(same_style & (tasks[:, None] != tasks[None, :]), k=1)
    if not pairs.any():
        raise ValueError(
            "no pair of trajectories with the same true style in different tasks "
            "(pass the commanded styles, or a tolerance atol > 0)"
        )
    i, j = np.nonzero(pairs)
    return float(np.linalg.norm(z[i] - z[j], axis=1).mean())


def _minmax(theta: np.ndarray) -> np.ndarray:
    """Each column scaled to [0, 1]; constant columns become 0."""
    lo, span = theta.min(axis=0), np.ptp(theta, axis=0)
    return (theta - lo) / np.where(span > 0, span, 1.0)


def monotonicity(latent_styles: object, true_styles: object) -> float:
    """|Spearman rank correlation| between pairwise true-style distances (each style dimension
    min-max normalised to [0, 1] first) and pairwise latent-style distances, over all pairs.
    0.0 when either set of distances is constant (e.g. a collapsed latent space)."""
    z = _matrix(latent_styles, "latent_styles")
    theta = _matrix(true_styles, "true_styles", len(z))
    if len(z) < 3:
        raise ValueError(f"monotonicity needs at least 3 trajectories; got {len(z)}")
    d_true, d_lat = pdist(_minmax(theta)), pdist(z)
    if np.ptp(d_true) == 0 or np.ptp(d_lat) == 0:
        return 0.0
    return abs_spearman(d_true, d_lat)


def monotonicity_raw(latent_styles: object, true_styles: object) -> float:
    """As `monotonicity`, but with the raw ‖Δθ‖ in the styles' own units, as the paper defines it
    (no per-dimension scaling: a dimension with a larger numeric range weighs more)."""
    z = _matrix(latent_styles, "latent_styles")
    theta = _matrix(true_styles, "true_styles", len(z))
    if len(z) < 3:
        raise ValueError(f"monotonicity needs at least 3 trajectories; got {len(z)}")
    d_true, d_lat = pdist(theta), pdist(z)
    if np.ptp(d_true) == 0 or np.ptp(d_lat) == 0:
        return 0.0
    return abs_spearman(d_true, d_lat)


def disentanglement(latent_styles: object, true_styles: object) -> float:
    """Max over one-to-one alignments of latent dimensions with style dimensions of the mean
    |Pearson r| of the aligned pairs. With different numbers of dimensions, min(d_latent, d_style)
    pairs are aligned (the best choice of which). A constant dimension correlates 0."""
    z = _matrix(latent_styles, "latent_styles")
    theta = _matrix(true_styles, "true_styles", len(z))
    if len(z) < 2:
        raise ValueError(f"disentanglement needs at least 2 trajectories; got {len(z)}")
    zc, tc = z - z.mean(axis=0), theta - theta.mean(axis=0)
    zn, tn = np.linalg.norm(zc, axis=0), np.linalg.norm(tc, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = (zc.T @ tc) / np.outer(zn, tn)
    r = np.abs(np.nan_to_num(np.where(np.outer(zn, tn) > 0, r, 0.0)))
    rows, cols = linear_sum_assignment(r, maximize=True)
    return float(r[rows, cols].mean())


from pecan.decoded import (  # noqa: E402  (the decoder-side metrics, SPEC §3)
    DecodedMetrics,
    decoded_metrics,
    decoded_metrics_from_styles,
    latent_grid,
    reference_styles,
)

__all__ = [
    "task_accuracy", "trajectory_error", "inconsistency", "monotonicity", "monotonicity_raw",
    "disentanglement", "DecodedMetrics", "decoded_metrics", "decoded_metrics_from_styles",
    "latent_grid", "reference_styles",
]
