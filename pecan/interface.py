"""The interface every style model in `pecan` offers (PECAN, its ablations, SeGMA, Joint VAE).

The app, the simulated participants and the metrics only use these methods, so any method can sit
behind the canonical square or the slider.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class StyleModel(Protocol):
    """A trained model with a discrete task latent and a continuous style latent."""

    n_tasks: int
    style_dim: int

    def encode_tasks(self, trajectories: np.ndarray) -> np.ndarray:
        """(N, T, D) states -> (N,) int latent task ids."""

    def encode_styles(self, trajectories: np.ndarray) -> np.ndarray:
        """(N, T, D) states -> (N, style_dim) latent styles (the canonical space)."""

    def decode(self, z: np.ndarray, task: int | None = None) -> np.ndarray:
        """Style z (style_dim,) -> (n_tasks, T, D) trajectories, or (T, D) for one task."""

    def save(self, path: str | Path) -> None:
        """Write a self-contained checkpoint."""
