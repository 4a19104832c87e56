"""`MethodModel`: what every trained model in `pecan` shares (PECAN and its ablations, SeGMA, Joint
VAE), as stable-baselines3's algorithms share `BaseAlgorithm`: the config, the one
`TrajectoryCodec`, the network, the training record, input checks, and save / load through the one
checkpoint format (`pecan.checkpoint`). A method adds its network and what its latents mean.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from .codec import TrajectoryCodec
from .stack import TrainingInfo, torch_threads


@contextlib.contextmanager
def one_thread() -> Iterator[None]:
    """Run torch on one intra-op thread without gradients, then restore the caller's setting.

    These networks are tiny: extra threads only add synchronisation, and on a loaded machine a
    2-thread decode took ~15 ms instead of ~0.4 ms (measured; see docs/pecan.md).
    """
    with torch_threads(1), torch.no_grad():  # the one thread manager (pecan.stack)
        yield


class MethodModel:
    """A trained model: `config` (with `n_tasks`, `style_dim`, `to_dict`), `codec`, `net` (eval
    mode), `method` (the benchmark name: "pecan", "ours-l", "segma", ...), `info` (`TrainingInfo`).

    Subclasses set `family` (the checkpoint's dispatch key) and implement `from_checkpoint`; extra
    fields their checkpoint needs come from `checkpoint_fields`.
    """

    family: ClassVar[str]

    def __init__(self, net: nn.Module, config: Any, codec: TrajectoryCodec, method: str,
                 info: TrainingInfo | None = None) -> None:
        self.net = net.eval()
        self.config = config
        self.codec = codec
        self.method = method
        self.info = info or TrainingInfo()
        self.n_tasks = config.n_tasks
        self.style_dim = config.style_dim

    # ---- inputs ----------------------------------------------------------------------------
    def _features(self, trajectories: object) -> torch.Tensor:
        """(N, T, D) states (or a list of (T_i, D)) -> (N, F) float32 network features."""
        return torch.from_numpy(self.codec.features(trajectories))

    def _states(self, features: torch.Tensor, tasks: list[int] | None = None) -> np.ndarray:
        """(..., F) network outputs -> (..., T, D) states in the input's units and length;
        `tasks`: the latent task of each column of (M, k, F) outputs (unused here)."""
        return self.codec.states(features.detach().numpy())

    def _style_tensor(self, z: np.ndarray) -> torch.Tensor:
        """A style (style_dim,) or styles (M, style_dim) as a float32 tensor, or ValueError."""
        arr = np.asarray(z, dtype=np.float32)
        if arr.ndim not in (1, 2) or arr.shape[-1] != self.style_dim:
            raise ValueError(
                f"z must have shape ({self.style_dim},) or (M, {self.style_dim}); got {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError("z contains NaN or inf")
        return torch.from_numpy(arr)

    def _tasks(self, task: int | None) -> list[int]:
        """All task ids for None, else [task] after checking it is an int in [0, n_tasks)."""
        if task is None:
            return list(range(self.n_tasks))
        if isinstance(task, bool) or not isinstance(task, (int, np.integer)):
            raise ValueError(f"task must be an int in [0, {self.n_tasks}); got {task!r}")
        if not 0 <= int(task) < self.n_tasks:
            raise ValueError(f"task must be in [0, {self.n_tasks}); got {task}")
        return [int(task)]

    def _decoded(self, z: np.ndarray, task: int | None,
                 decode: Callable[[torch.Tensor, list[int]], torch.Tensor]) -> np.ndarray:
        """Shape handling of `decode` for every method: `decode(z (M, d), tasks) -> (M, k, F)`
        features; returns (n_tasks, T, D) or (T, D) for one z, (M, n_tasks, T, D) or (M, T, D)."""
        zt = self._style_tensor(z)
        single = zt.ndim == 1
        tasks = self._tasks(task)
        with one_thread():
            feats = decode(zt.reshape(-1, self.style_dim), tasks)
        states = self._states(feats, tasks)
        if task is not None:
            states = states[:, 0]
        return states[0] if single else states

    # ---- checkpoints ------------------------------------------------------------------------
    def checkpoint_fields(self) -> dict[str, Any]:
        """Family-specific entries of the checkpoint beside the shared ones (none by default)."""
        return {}

    @classmethod
    def from_checkpoint(cls, payload: dict[str, Any], path: Path) -> "MethodModel":
        """Rebuild the model from a checked checkpoint dict (`pecan.checkpoint.read_payload`)."""
        raise NotImplementedError

    def save(self, path: str | Path) -> None:
        """Write the versioned checkpoint atomically (`pecan.checkpoint`)."""
        from .checkpoint import save_checkpoint

        save_checkpoint(self, path)

    @classmethod
    def load(cls, path: str | Path) -> Any:
        """Read a checkpoint of this family (old formats included); `CheckpointError` if it does not fit."""
        from .checkpoint import load_checkpoint

        return load_checkpoint(path, family=cls.family)

