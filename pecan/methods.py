"""The benchmark's methods by name, what supervision each gets, and loading any saved model.

    from pecan.methods import METHODS, load_model
    spec = METHODS["segma"]
    model = spec(trajectories, labels, n_tasks=2, style_dim=2, seed=0)

`labels` is what `spec.labels` names, on the same demos for every method:
  pecan         "extremes"     style labels on the extreme corners (SPEC §2), library defaults
  pecan-paper   "extremes"     the same with the paper's two losses only (`PAPER_LOSSES`)
  pecan-no-corners "extremes"  the defaults without the declared corners (the classifier starts at
                               random, as the paper's: the paper's method does not know which
                               extremes are opposite ends of a dimension)
  pecan-measured "extremes"    PECAN plus the measured-style term (`pecan.measured`): needs the
                               environment's differentiable style measure (`style_measure=`)
  ours-l        "none"         PECAN without labels (labels ignored)
  ours-x        "intermediate" PECAN with labels on intermediate styles (another demo selection)
  segma         "tasks"        the true task of every demo (task labels, not style labels)
  jointvae-low  "none"         unsupervised Joint VAE, preset favouring reconstruction
  jointvae-high "none"         unsupervised Joint VAE, preset favouring disentangling
`spec.selection` is the label mode a training-set selection must use ("extremes" for all but
ours-x). `max_steps` caps optimiser steps (smoke tests); None keeps each method's tuned default.

Profiles (`get_method(name, profile)`, docs/benchmark.md "Profiles"):
  ours   `METHODS`: today's methods; SeGMA and Joint VAE also get PECAN's generic restart help (up
         to 8 extra restarts while every restart leaves a latent task empty).
  paper  `PAPER_METHODS`: every method as its paper or reference code trains it: pecan, ours-l
         and ours-x with `PecanConfig.paper` (the reference code's networks, input and loop);
         SeGMA with the PECAN authors' SeGMA settings (`SEGMA_PAPER`); Joint VAE with Dupont's
         optimiser and capacity schedule (`JOINTVAE_PAPER`). `pecan-paper` (the paper's two
         losses on *our* schedule) and `pecan-measured` are `ours` methods only.
"""

from __future__ import annotations

import dataclasses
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
        corners = None if method == "pecan-no-corners" else label_corners
        if corners is not None and np.shape(corners)[1:] != (style_dim,):
            corners = None  # a style-dimension sweep: the declared corners are of another cube
        return train_pecan(trajs, _labels(labels, len(trajs)), cfg, seed, label_corners=corners, method=method,
                           style_measure=style_measure)

    return train


# PECAN's generic restart help, given to the baselines in the `ours` profile: as many extra
# restarts as PECAN's `collapse_restarts` default while every restart leaves a latent task empty.
OURS_BASELINE_HELP: dict[str, object] = {"collapse_restarts": 8}

# SeGMA as the PECAN authors' only public SeGMA trains it (VT-Collab/PECAN
# `robot_study/train_baseline.py` and `models.py`): encoder in->32->16->d and decoder d->16->32->in
# with tanh, Xavier-uniform weights and zero biases, the reconstruction MSE averaged, the masked
# task cross-entropy weighted 2, Adam lr 2e-3, 8000 epochs of shuffled minibatches of 9, one
# initialisation, no early stopping (min_steps = max_steps).
SEGMA_PAPER: dict[str, object] = {
    "hidden": (32, 16), "activation": "tanh", "init": "xavier", "recon_sum": False, "ce_weight": 2.0,
    "cw_weight": 1.0, "lr": 2e-3, "batch_size": 9, "max_steps": 8000, "min_steps": 8000, "n_restarts": 1,
}

# Joint VAE with the optimiser and capacity schedule of Dupont (2018, MNIST): Adam lr 5e-4, batch
# 64 (the whole training set here), Gumbel temperature 0.67, capacities raised linearly over
# 25000 iterations, one initialisation, no early stopping. The PECAN paper names a Low and a High
# variant without their weights: the presets' gamma and continuous capacity are kept.
JOINTVAE_PAPER: dict[str, object] = {
    "lr": 5e-4, "batch_size": 64, "temperature": 0.67, "capacity_steps": 25000, "max_steps": 25000, "n_restarts": 1,
}


def _segma_with(settings: dict[str, object]) -> Trainer:
    def train(trajs: np.ndarray, labels: np.ndarray | None, n_tasks: int, style_dim: int, seed: int,
              max_steps: int | None, label_corners: np.ndarray | None = None) -> StyleModel:
        from pecan.baselines.segma import SegmaConfig, train_segma

        cfg = SegmaConfig(n_tasks=n_tasks, style_dim=style_dim, **settings)  # type: ignore[arg-type]
        if max_steps is not None:
            cfg = dataclasses.replace(cfg, max_steps=int(max_steps), min_steps=min(cfg.min_steps, int(max_steps)))
        return train_segma(trajs, _labels(labels, len(trajs)), cfg, seed)

    return train


def _jointvae(preset: str, settings: dict[str, object] | None = None) -> Trainer:
    def train(trajs: np.ndarray, labels: np.ndarray | None, n_tasks: int, style_dim: int, seed: int,
              max_steps: int | None, label_corners: np.ndarray | None = None) -> StyleModel:
        from pecan.baselines.jointvae import jointvae_config, train_jointvae

        over = dict(settings or OURS_BASELINE_HELP)
        if max_steps is not None:
            over.update({"max_steps": int(max_steps), "capacity_steps": max(1, int(max_steps) // 2)})
        return train_jointvae(trajs, jointvae_config(n_tasks, style_dim, preset, **over), seed)

    return train


def _pecan_paper(method: str) -> Trainer:
    """pecan, ours-l, ours-x with `PecanConfig.paper` (no declared corners: the reference has none)."""
    def train(trajs: np.ndarray, labels: np.ndarray | None, n_tasks: int, style_dim: int, seed: int,
              max_steps: int | None, label_corners: np.ndarray | None = None) -> StyleModel:
        from pecan import PecanConfig
        from pecan.ablations import train_ours_l, train_ours_x
        from pecan.training import train_pecan

        cfg = PecanConfig.paper(n_tasks, style_dim)
        if max_steps is not None:
            cfg = cfg.replace(max_steps=int(max_steps))
        if method == "ours-l":
            return train_ours_l(trajs, None, cfg, seed)
        if method == "ours-x":
            return train_ours_x(trajs, _labels(labels, len(trajs)), cfg, seed)
        return train_pecan(trajs, _labels(labels, len(trajs)), cfg, seed, method=method)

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
        MethodSpec("pecan-no-corners", "extremes",
                   "PECAN without the declared corners (classifier started at random, as the paper's)",
                   _pecan("pecan-no-corners")),
        MethodSpec("pecan-measured", "extremes", "PECAN plus the measured-style term (the env's style measure)",
                   _pecan("pecan-measured"), uses_measure=True),
        MethodSpec("ours-l", "none", "PECAN without labels (reconstruction only)", _pecan("ours-l")),
        MethodSpec("ours-x", "intermediate", "PECAN with labels on intermediate styles", _pecan("ours-x")),
        MethodSpec("segma", "tasks", "SeGMA, Gaussian mixture autoencoder with task labels",
                   _segma_with(OURS_BASELINE_HELP)),
        MethodSpec("jointvae-low", "none", "Joint VAE, weights favouring reconstruction", _jointvae("low")),
        MethodSpec("jointvae-high", "none", "Joint VAE, weights favouring disentangling", _jointvae("high")),
    )
}

PAPER_METHODS: dict[str, MethodSpec] = {
    spec.name: spec
    for spec in (
        MethodSpec("pecan", "extremes", "PECAN as its reference code trains it (PecanConfig.paper)",
                   _pecan_paper("pecan")),
        MethodSpec("ours-l", "none", "Ours-L with the reference code's networks and loop", _pecan_paper("ours-l")),
        MethodSpec("ours-x", "intermediate", "Ours-X with the reference code's networks and loop",
                   _pecan_paper("ours-x")),
        MethodSpec("segma", "tasks", "SeGMA with the PECAN authors' SeGMA settings", _segma_with(SEGMA_PAPER)),
        MethodSpec("jointvae-low", "none", "Joint VAE (Low) with Dupont's optimiser and schedule",
                   _jointvae("low", JOINTVAE_PAPER)),
        MethodSpec("jointvae-high", "none", "Joint VAE (High) with Dupont's optimiser and schedule",
                   _jointvae("high", JOINTVAE_PAPER)),
    )
}

PROFILES: dict[str, dict[str, MethodSpec]] = {"ours": METHODS, "paper": PAPER_METHODS}


def get_method(name: str, profile: str = "ours") -> MethodSpec:
    """The method called `name` in `profile` ("ours" or "paper"); ValueError listing the valid
    names otherwise."""
    if profile not in PROFILES:
        raise ValueError(f"unknown profile {profile!r}; valid profiles: {', '.join(PROFILES)}")
    methods = PROFILES[profile]
    if name not in methods:
        raise ValueError(f"unknown method {name!r}; valid methods: {', '.join(methods)}"
                         + ("" if profile == "ours" else f" (profile {profile})"))
    return methods[name]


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
