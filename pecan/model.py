"""`PecanModel`: a trained PECAN model with an arrays-in, arrays-out interface (`StyleModel`)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .clusters import ClusterStandardizer
from .codec import TrajectoryCodec
from .config import PecanConfig
from .network import PecanNet
from .stack import TrainingInfo


@contextlib.contextmanager
def one_thread() -> Iterator[None]:
    """Run torch on one intra-op thread, then restore the caller's setting.

    These networks are tiny: extra threads only add synchronisation, and on a loaded machine a
    2-thread decode took ~15 ms instead of ~0.4 ms (measured; see docs/pecan.md).
    """
    old = torch.get_num_threads()
    if old != 1:
        torch.set_num_threads(1)
    try:
        with torch.no_grad():
            yield
    finally:
        if old != 1:
            torch.set_num_threads(old)


class PecanModel:
    """Task encoder, style encoder and decoder of a trained PECAN model (see docs/pecan.md).

    Attributes: `n_tasks`, `style_dim`, `n_label_classes`, `config`, `codec`, `method` (a name for
    checkpoints and reports: "pecan", "ours-l", ...), `info` (a `TrainingInfo`), `standardizer`
    (the style encoder's per-cluster standardisation, a `ClusterStandardizer`; None when the
    style encoder sees the pooled features).
    """

    def __init__(
        self,
        net: PecanNet,
        config: PecanConfig,
        codec: TrajectoryCodec,
        n_label_classes: int,
        method: str = "pecan",
        info: TrainingInfo | None = None,
        standardizer: ClusterStandardizer | None = None,
    ) -> None:
        self.net = net.eval()
        self.config = config
        self.codec = codec
        self.n_label_classes = int(n_label_classes)
        self.method = method
        self.info = info or TrainingInfo()
        self.standardizer = standardizer
        self.n_tasks = config.n_tasks
        self.style_dim = config.style_dim

    # ---- encoding -------------------------------------------------------------------------
    def _features(self, trajectories: object) -> torch.Tensor:
        return torch.from_numpy(self.codec.features(trajectories))

    def _style_input(self, feats: torch.Tensor) -> torch.Tensor:
        """The style encoder's input for codec features (per-cluster standardised if fitted)."""
        if self.standardizer is None:
            return feats
        within = torch.from_numpy(self.standardizer.transform(feats.numpy()))
        return torch.cat([feats, within], dim=-1) if self.config.style_normalization == "both" else within

    def encode_tasks(self, trajectories: object) -> np.ndarray:
        """(N, T, D) states (or a list of (T_i, D)) -> (N,) int latent task ids (argmax, no noise)."""
        with one_thread():
            return self.net.task_logits(self._features(trajectories)).argmax(dim=-1).numpy()

    def encode_styles(self, trajectories: object) -> np.ndarray:
        """(N, T, D) states -> (N, style_dim) float64 latent styles in [-1, 1]."""
        with one_thread():
            return self.net.style(self._style_input(self._features(trajectories))).double().numpy()

    def classify_styles(self, z: np.ndarray) -> np.ndarray:
        """(N, style_dim) styles -> (N, n_label_classes) label-class probabilities."""
        zt = self._style_tensor(z).reshape(-1, self.style_dim)
        with one_thread():
            return torch.softmax(self.net.classifier(zt), dim=-1).double().numpy()

    # ---- decoding -------------------------------------------------------------------------
    def _style_tensor(self, z: np.ndarray) -> torch.Tensor:
        arr = np.asarray(z, dtype=np.float32)
        if arr.ndim not in (1, 2) or arr.shape[-1] != self.style_dim:
            raise ValueError(
                f"z must have shape ({self.style_dim},) or (M, {self.style_dim}); got {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError("z contains NaN or inf")
        return torch.from_numpy(arr)

    def decode(self, z: np.ndarray, task: int | None = None) -> np.ndarray:
        """Decode a style in every task, or in one task, as states in the input's units.

        z (style_dim,) -> (n_tasks, T, D), or (T, D) with `task=k`;
        z (M, style_dim) -> (M, n_tasks, T, D), or (M, T, D) with `task=k`.
        T is the training trajectories' length. The canonical space is [-1, 1]^d; points outside
        are decoded as given (extrapolation).
        """
        zt = self._style_tensor(z)
        single = zt.ndim == 1
        zt = zt.reshape(-1, self.style_dim)
        if task is None:
            tasks = list(range(self.n_tasks))
        else:
            if isinstance(task, bool) or not isinstance(task, (int, np.integer)):
                raise ValueError(f"task must be an int in [0, {self.n_tasks}); got {task!r}")
            if not 0 <= int(task) < self.n_tasks:
                raise ValueError(f"task must be in [0, {self.n_tasks}); got {task}")
            tasks = [int(task)]
        m, k = zt.shape[0], len(tasks)
        onehot = torch.zeros(m, k, self.n_tasks)
        onehot[:, range(k), tasks] = 1.0
        with one_thread():
            feats = self.net.decode(onehot, zt[:, None, :].expand(m, k, self.style_dim))
        states = self.codec.states(feats.numpy())  # (M, k, T, D)
        if task is not None:
            states = states[:, 0]
        return states[0] if single else states

    def reconstruct(self, trajectories: object) -> np.ndarray:
        """Encode then decode each trajectory in its own latent task: (N, T, D) in input units."""
        feats = self._features(trajectories)
        with one_thread():
            out = self.net.decode(self.net.task_onehot(feats), self.net.style(self._style_input(feats)))
        return self.codec.states(out.numpy())

    # ---- checkpoints ----------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write weights, config, normaliser, lengths and format version to `path`."""
        from .checkpoint import save_checkpoint

        save_checkpoint(self, path)

    @classmethod
    def load(cls, path: str | Path) -> "PecanModel":
        """Read a checkpoint written by `save`; clear `CheckpointError` when it does not fit."""
        from .checkpoint import load_checkpoint

        return load_checkpoint(path)

    def __repr__(self) -> str:
        return (
            f"PecanModel(method={self.method!r}, n_tasks={self.n_tasks}, style_dim={self.style_dim}, "
            f"T={self.codec.out_len}, D={self.codec.state_dim})"
        )
