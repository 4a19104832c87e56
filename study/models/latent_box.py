"""The latent box: the square's and the slider's [-1, 1]^d span the box of the encoded style codes
of the labelled extremes (see `study.engine.resources.LoadedModel` and docs/engine.md)."""

from __future__ import annotations

from typing import Any

import numpy as np


def latent_box(model: Any, trajectories: np.ndarray, labels: np.ndarray) -> tuple[list[float], list[float]]:
    """Per latent dimension, (min, max) of the style codes of the labelled demos (labels >= 0):
    the box the interface's [-1, 1]^d is mapped onto (see `LoadedModel`)."""
    labelled = np.asarray(labels) >= 0
    if not labelled.any():
        raise ValueError("no labelled demos to span the canonical space")
    codes = np.asarray(model.encode_styles(np.asarray(trajectories)[labelled]), dtype=np.float64)
    low, high = codes.min(axis=0), codes.max(axis=0)
    flat = high - low < 1e-6  # a degenerate dimension: keep a small box around it
    low, high = np.where(flat, low - 0.5, low), np.where(flat, high + 0.5, high)
    return [float(x) for x in low], [float(x) for x in high]
