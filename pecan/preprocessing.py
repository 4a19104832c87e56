"""Shared array preprocessing for PECAN and its baselines: validation, resampling, normalisation.

Every model in `pecan` sees trajectories as float arrays (N, T, D) of states. Inside, trajectories
are resampled to a fixed length and each state dimension is standardised with statistics computed
on the training set; the statistics travel with the model's checkpoint so decoded trajectories come
back in the input's units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def validate_trajectories(trajectories: object, name: str = "trajectories") -> np.ndarray:
    """Return `trajectories` as a float64 array (N, T, D), or raise ValueError naming the problem."""
    arr = np.asarray(trajectories, dtype=np.float64)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3:
        raise ValueError(f"{name} must have shape (N, T, D); got shape {arr.shape}")
    if arr.shape[0] < 1 or arr.shape[1] < 2 or arr.shape[2] < 1:
        raise ValueError(f"{name} needs N>=1, T>=2, D>=1; got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = np.argwhere(bad)[0]
        raise ValueError(
            f"{name} contain NaN or inf ({int(bad.sum())} values; first at trajectory {idx[0]}, "
            f"step {idx[1]}, dim {idx[2]})"
        )
    return arr


def resample(trajectories: np.ndarray, length: int) -> np.ndarray:
    """Linearly resample (N, T, D) trajectories in time to (N, length, D), keeping both ends."""
    arr = np.asarray(trajectories, dtype=np.float64)
    n, t, d = arr.shape
    if t == length:
        return arr.copy()
    src = np.linspace(0.0, 1.0, t)
    dst = np.linspace(0.0, 1.0, length)
    out = np.empty((n, length, d))
    for i in range(n):
        for j in range(d):
            out[i, :, j] = np.interp(dst, src, arr[i, :, j])
    return out


@dataclass(frozen=True)
class Normalizer:
    """Per-state-dimension standardisation: (x - mean) / std, with std floored to avoid /0."""

    mean: np.ndarray  # (D,)
    std: np.ndarray  # (D,)

    @classmethod
    def fit(cls, trajectories: np.ndarray, min_std: float = 1e-6) -> "Normalizer":
        """Fit mean and std over all trajectories and time steps of (N, T, D) data."""
        flat = np.asarray(trajectories, dtype=np.float64).reshape(-1, trajectories.shape[-1])
        std = flat.std(axis=0)
        return cls(mean=flat.mean(axis=0), std=np.maximum(std, min_std))

    def transform(self, trajectories: np.ndarray) -> np.ndarray:
        return (np.asarray(trajectories, dtype=np.float64) - self.mean) / self.std

    def inverse(self, normalised: np.ndarray) -> np.ndarray:
        return np.asarray(normalised, dtype=np.float64) * self.std + self.mean

    def to_dict(self) -> dict[str, list[float]]:
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, list[float]]) -> "Normalizer":
        return cls(mean=np.asarray(data["mean"], float), std=np.asarray(data["std"], float))


def interpolation_matrix(src_len: int, dst_len: int) -> np.ndarray:
    """(dst_len, src_len) matrix W with W @ x == linear resampling of x (src_len, ...) in time.

    The same resampling as `resample` (both ends kept), as one matrix product: cheap to apply to a
    batch, and what decoders use to return trajectories at the caller's length.
    """
    if src_len < 1 or dst_len < 1:
        raise ValueError(f"lengths must be >= 1; got src_len={src_len}, dst_len={dst_len}")
    if src_len == 1:
        return np.ones((dst_len, 1))
    pos = np.linspace(0.0, src_len - 1.0, dst_len)
    lo = np.minimum(np.floor(pos).astype(int), src_len - 2)
    frac = pos - lo
    w = np.zeros((dst_len, src_len))
    rows = np.arange(dst_len)
    w[rows, lo] = 1.0 - frac
    w[rows, lo + 1] += frac
    return w


def whitening_projection(features: np.ndarray, rel_eps: float = 1e-2, rel_rank_tol: float = 1e-6) -> np.ndarray:
    """(F, k) matrix P such that (features - their mean) @ P has ~unit variance along each of the
    k principal directions of `features` (N, F): regularised PCA whitening.

    Direction i is scaled by 1 / sqrt(var_i + rel_eps * var_max), so directions of tiny variance
    are not blown up; directions with singular value below rel_rank_tol * the largest are dropped
    (k <= min(N - 1, F)). Small but systematic differences between demonstrations (a style that
    moves a few states by little) then weigh as much as large ones (the task, the speed).
    """
    x = np.asarray(features, dtype=np.float64)
    if x.ndim != 2 or len(x) < 2:
        raise ValueError(f"whitening needs (N >= 2, F) features; got shape {x.shape}")
    x = x - x.mean(axis=0)
    _, s, vt = np.linalg.svd(x, full_matrices=False)
    keep = s > rel_rank_tol * max(s[0], 1e-300)
    var = s[keep] ** 2 / len(x)
    return (vt[keep].T / np.sqrt(var + rel_eps * var[0])).astype(np.float64)
