"""Input validation shared by the belief, the user model and the acquisition functions."""

from __future__ import annotations

from typing import Any

import numpy as np


def as_feature_vector(x: Any, dim: int, name: str) -> np.ndarray:
    """Return `x` as a finite float vector of length `dim`, or raise ValueError naming `name`."""
    arr = np.array(x, dtype=float)  # a copy: callers may keep it
    if arr.shape != (dim,):
        raise ValueError(f"{name} must have shape ({dim},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def as_pool(pool_features: Any, dim: int) -> np.ndarray:
    """Return the pool as a finite (n, dim) float array with at least one row, or raise ValueError."""
    arr = np.asarray(pool_features, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise ValueError(f"pool_features must have shape (n, {dim}) to match the belief, got {arr.shape}")
    if arr.shape[0] == 0:
        raise ValueError("pool_features is empty")
    if not np.all(np.isfinite(arr)):
        raise ValueError("pool_features contains NaN or infinite values")
    return arr


def as_unit_vector(w: Any, name: str) -> np.ndarray:
    """Return `w` (a finite, non-zero 1-D vector) scaled to unit norm, or raise ValueError."""
    arr = np.asarray(w, dtype=float)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D vector, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    norm = float(np.linalg.norm(arr))
    if norm == 0.0:
        raise ValueError(f"{name} must be non-zero")
    return arr / norm


def check_preferred(preferred: Any) -> int:
    """Return `preferred` as 0 or 1, or raise ValueError."""
    if isinstance(preferred, (bool, np.bool_)) or not isinstance(preferred, (int, np.integer)):
        raise ValueError(f"preferred must be 0 (first) or 1 (second), got {preferred!r}")
    if preferred not in (0, 1):
        raise ValueError(f"preferred must be 0 (first) or 1 (second), got {preferred!r}")
    return int(preferred)


def check_beta(beta: Any) -> float:
    """Return the rationality coefficient as a positive finite float, or raise ValueError."""
    try:
        value = float(beta)
    except (TypeError, ValueError):
        raise ValueError(f"beta must be a positive number, got {beta!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"beta must be a positive finite number, got {beta!r}")
    return value


def make_rng(rng: Any) -> np.random.Generator:
    """Accept a numpy Generator, an int seed or None (fresh OS entropy)."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or (isinstance(rng, (int, np.integer)) and not isinstance(rng, bool)):
        return np.random.default_rng(rng)
    raise ValueError(f"rng must be a numpy Generator, an int seed or None, got {type(rng).__name__}")
