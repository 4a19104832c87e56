"""`PecanModel`: a trained PECAN model with an arrays-in, arrays-out interface (`StyleModel`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from .clusters import ClusterStandardizer
from .codec import TrajectoryCodec
from .config import PecanConfig
from .network import PecanNet
from .base import MethodModel, one_thread
from .stack import TrainingInfo


class PecanModel(MethodModel):
    """Task encoder, style encoder and decoder of a trained PECAN model (see docs/pecan.md).

    Attributes: `n_tasks`, `style_dim`, `n_label_classes`, `config`, `codec`, `method` (a name for
    checkpoints and reports: "pecan", "ours-l", ...), `info` (a `TrainingInfo`), `standardizer`
    (the style encoder's per-cluster standardisation, a `ClusterStandardizer`; None when the
    style encoder sees the pooled features), `task_starts` ((n_tasks, D) start state a decoded
    trajectory of each latent task begins at, for the reference input of per-step deltas,
    `pecan.codec.ActionCodec`; None otherwise).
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
        task_starts: np.ndarray | None = None,
    ) -> None:
        super().__init__(net, config, codec, method, info)
        self.n_label_classes = int(n_label_classes)
        self.standardizer = standardizer
        self.task_starts = None if task_starts is None else np.asarray(task_starts, dtype=np.float64)

    def _states(self, features: torch.Tensor, tasks: list[int] | None = None) -> np.ndarray:
        """As `MethodModel._states`; with `task_starts`, each column of (M, k, F) outputs starts at
        its latent task's start state."""
        if self.task_starts is None or tasks is None:
            return super()._states(features, tasks)
        return self.codec.states(features.detach().numpy(), starts=self.task_starts[tasks])

    family = "pecan"

    # ---- encoding -------------------------------------------------------------------------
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
    def decode(self, z: np.ndarray, task: int | None = None) -> np.ndarray:
        """Decode a style in every task, or in one task, as states in the input's units.

        z (style_dim,) -> (n_tasks, T, D), or (T, D) with `task=k`;
        z (M, style_dim) -> (M, n_tasks, T, D), or (M, T, D) with `task=k`.
        T is the training trajectories' length. The canonical space is [-1, 1]^d; points outside
        are decoded as given (extrapolation).
        """
        def run(zt: torch.Tensor, tasks: list[int]) -> torch.Tensor:
            m, k = zt.shape[0], len(tasks)
            onehot = torch.zeros(m, k, self.n_tasks)
            onehot[:, range(k), tasks] = 1.0
            return self.net.decode(onehot, zt[:, None, :].expand(m, k, self.style_dim))

        return self._decoded(z, task, run)

    def reconstruct(self, trajectories: object) -> np.ndarray:
        """Encode then decode each trajectory in its own latent task: (N, T, D) in input units."""
        feats = self._features(trajectories)
        with one_thread():
            out = self.net.decode(self.net.task_onehot(feats), self.net.style(self._style_input(feats)))
        if self.task_starts is not None:  # deltas: each reconstruction starts where its input does
            return self.codec.states(out.numpy(), starts=self.codec.first_states(trajectories))
        return self.codec.states(out.numpy())

    # ---- checkpoints ----------------------------------------------------------------------
    def checkpoint_fields(self) -> dict[str, Any]:
        return {
            "n_label_classes": self.n_label_classes,
            "n_encoder_inputs": None if self.net.input_projection is None else self.net.input_projection.shape[1],
            "standardizer": None if self.standardizer is None else self.standardizer.to_dict(),
            "task_starts": None if self.task_starts is None else self.task_starts.tolist(),
        }

    @classmethod
    def from_checkpoint(cls, payload: dict[str, Any], path: Path) -> "PecanModel":
        from .checkpoint import pecan_from_payload

        return pecan_from_payload(payload, path)

    def __repr__(self) -> str:
        return (
            f"PecanModel(method={self.method!r}, n_tasks={self.n_tasks}, style_dim={self.style_dim}, "
            f"T={self.codec.out_len}, D={self.codec.state_dim})"
        )
