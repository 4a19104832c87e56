"""The benchmark's methods by name, what supervision each gets, and loading any saved model.

    from pecan.methods import METHODS, load_model
    spec = METHODS["segma"]
    model = spec(trajectories, labels, n_tasks=2, style_dim=2, seed=0)

`labels` is what `spec.labels` names, on the same demos for every method:
  pecan         "extremes"     style labels on the extreme corners (SPEC §2), library defaults
  pecan-paper   "extremes"     the same with the paper's two losses only (`PAPER_LOSSES`)
  pecan-measured "extremes"    PECAN plus the measured-style term (`pecan.measured`): needs the
                               environment's differentiable style measure (`style_measure=`)
  ours-l        "none"         PECAN without labels (labels ignored)
  ours-x        "intermediate" PECAN with labels on intermediate styles (another demo selection)
  segma         "tasks"        the true task of every demo (task labels, not style labels)
  jointvae-low  "none"         unsupervised Joint VAE, preset favouring reconstruction
  jointvae-high "none"         unsupervised Joint VAE, preset favouring disentangling
`spec.selection` is the label mode a training-set selection must use ("extremes" for all but
ours-x). `max_steps` caps optimiser steps (smoke tests); None keeps each method's tuned default.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from pecan.interface import StyleModel

LABEL_KINDS = ("extremes", "intermediate", "tasks", "none")
Trainer = Callable[..., StyleModel]


@dataclass(frozen=True)
class MethodSpec:
    """A named trainer and the kind of labels it is given."""

    name: str
    labels: str
    description: str
    train: Trainer
    uses_measure: bool = False

    @property
    def selection(self) -> str:
        """Label mode of the training-set selection this method's demos come from."""
        return "intermediate" if self.labels == "intermediate" else "extremes"

    def __call__(
        self,
        trajectories: np.ndarray,
        labels: np.ndarray | None,
        n_tasks: int,
        style_dim: int,
        seed: int = 0,
        max_steps: int | None = None,
        label_corners: np.ndarray | None = None,
        style_measure: object | None = None,
    ) -> StyleModel:
        """Train on `trajectories` with `labels`; `label_corners` (m, d) ±1 declares each extreme
        class's corner of the style cube (used by PECAN when the classes are the extremes);
        `style_measure` (a `pecan.measured.StyleMeasure`) is required by, and only given to, the
        methods with `uses_measure`."""
        if self.uses_measure:
            if style_measure is None:
                raise ValueError(f"{self.name} needs the environment's differentiable style measure (style_measure=)")
            return self.train(trajectories, labels, n_tasks, style_dim, int(seed), max_steps, label_corners,
                              style_measure)
        return self.train(trajectories, labels, n_tasks, style_dim, int(seed), max_steps, label_corners)


def _pecan(method: str) -> Trainer:
    def train(trajs: np.ndarray, labels: np.ndarray | None, n_tasks: int, style_dim: int, seed: int,
              max_steps: int | None, label_corners: np.ndarray | None = None,
              style_measure: object | None = None) -> StyleModel:
        from pecan import PecanConfig
        from pecan.ablations import train_ours_l, train_ours_x
        from pecan.config import PAPER_LOSSES
        from pecan.training import train_pecan

        cfg = PecanConfig(n_tasks=n_tasks, style_dim=style_dim)
        if method == "pecan-paper":
            cfg = cfg.replace(**PAPER_LOSSES)
        if max_steps is not None:
            cfg = cfg.replace(max_steps=int(max_steps))
        if method == "ours-l":
            return train_ours_l(trajs, None, cfg, seed)
        if method == "ours-x":
            return train_ours_x(trajs, _labels(labels, len(trajs)), cfg, seed)
        corners = label_corners
        if corners is not None and np.shape(corners)[1:] != (style_dim,):
            corners = None  # a style-dimension sweep: the declared corners are of another cube
        return train_pecan(trajs, _labels(labels, len(trajs)), cfg, seed, label_corners=corners, method=method,
                           style_measure=style_measure)

    return train


def _segma(trajs: np.ndarray, labels: np.ndarray | None, n_tasks: int, style_dim: int, seed: int,
           max_steps: int | None, label_corners: np.ndarray | None = None) -> StyleModel:
    from pecan.baselines.segma import SegmaConfig, train_segma

    cfg = SegmaConfig(n_tasks=n_tasks, style_dim=style_dim)
    if max_steps is not None:
        cfg = SegmaConfig(n_tasks, style_dim, max_steps=int(max_steps), min_steps=min(cfg.min_steps, int(max_steps)))
    return train_segma(trajs, _labels(labels, len(trajs)), cfg, seed)


def _jointvae(preset: str) -> Trainer:
    def train(trajs: np.ndarray, labels: np.ndarray | None, n_tasks: int, style_dim: int, seed: int,
              max_steps: int | None, label_corners: np.ndarray | None = None) -> StyleModel:
        from pecan.baselines.jointvae import jointvae_config, train_jointvae

        over = {}
        if max_steps is not None:
            over = {"max_steps": int(max_steps), "capacity_steps": max(1, int(max_steps) // 2)}
        return train_jointvae(trajs, jointvae_config(n_tasks, style_dim, preset, **over), seed)

    return train


def _labels(labels: np.ndarray | None, n: int) -> np.ndarray:
    if labels is None:
        raise ValueError("this method needs labels (an int array, -1 = unlabeled)")
    arr = np.asarray(labels)
    if arr.shape != (n,):
        raise ValueError(f"labels must have shape ({n},) to match the trajectories; got {arr.shape}")
    return arr


METHODS: dict[str, MethodSpec] = {
    spec.name: spec
    for spec in (
        MethodSpec("pecan", "extremes", "PECAN with style labels on the extremes", _pecan("pecan")),
        MethodSpec("pecan-paper", "extremes", "PECAN with the paper's two losses only", _pecan("pecan-paper")),
        MethodSpec("pecan-measured", "extremes", "PECAN plus the measured-style term (the env's style measure)",
                   _pecan("pecan-measured"), uses_measure=True),
        MethodSpec("ours-l", "none", "PECAN without labels (reconstruction only)", _pecan("ours-l")),
        MethodSpec("ours-x", "intermediate", "PECAN with labels on intermediate styles", _pecan("ours-x")),
        MethodSpec("segma", "tasks", "SeGMA, Gaussian mixture autoencoder with task labels", _segma),
        MethodSpec("jointvae-low", "none", "Joint VAE, weights favouring reconstruction", _jointvae("low")),
        MethodSpec("jointvae-high", "none", "Joint VAE, weights favouring disentangling", _jointvae("high")),
    )
}


def get_method(name: str) -> MethodSpec:
    """The method called `name`; ValueError listing the valid names otherwise."""
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; valid methods: {', '.join(METHODS)}")
    return METHODS[name]


def training_labels(spec: MethodSpec, selection_labels: np.ndarray, task_ids: np.ndarray) -> np.ndarray:
    """The labels `spec` is trained with, from a selection's style labels and the demos' task ids."""
    if spec.labels == "tasks":
        return np.asarray(task_ids, dtype=np.int64)
    if spec.labels == "none":
        return np.full(len(selection_labels), -1, dtype=np.int64)
    return np.asarray(selection_labels, dtype=np.int64)


def load_model(path: str | Path) -> StyleModel:
    """Load a checkpoint of any method (`pecan.checkpoint`: the class its family names; older
    PECAN and baseline formats included)."""
    from pecan.checkpoint import load_checkpoint

    return load_checkpoint(path)
