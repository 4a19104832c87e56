"""SeGMA: a semi-supervised Gaussian-mixture autoencoder (Śmieja et al. 2020), as the PECAN authors used it.

One latent space R^d in which every task is a Gaussian component N(μ_t, I) with a learnable mean and
uniform prior. Loss over the training demos:

    L = MSE(x, dec(enc(x)))                         reconstruction of the normalised states
      + cw_weight * log d²_CW(enc(X), mixture)      Cramér–Wold distance (see `cramer_wold`)
      + ce_weight * CE(p(t | z), task label)         on task-labelled demos only (masked)

with p(t | z) ∝ exp(-|z - μ_t|² / 2). The latent task of a trajectory is argmax_t p(t | z); its style
is z - μ_t (unbounded, in latent units). Decoding style s in task t decodes s + μ_t, so a style moves
from task a to task b by adding μ_b - μ_a.

Minibatch Cramér–Wold term: the distance's sample part costs O(n²) per step (all pairs of latents),
which made SeGMA the slowest method on the large training sets (polynomial-5's 244 demos: 149 s of
CPU per model, polynomial-6's 730: ~9× that per step). SeGMA (Śmieja et al., "SeGMA: Semi-Supervised
Gaussian Mixture Auto-Encoder", IEEE TNNLS 2021, arXiv:1906.09333) is a Wasserstein auto-encoder and,
like the Cramér–Wold auto-encoder it builds on (Knop et al., JMLR 21, 2020), is trained by minibatch
gradient descent with the distance taken on each minibatch. So when a training set holds more than
`cw_batch` demos, every step takes the Cramér–Wold term on `cw_batch` latents drawn without
replacement by the restart's generator (`cramer_wold.cramer_wold_sq_sampled`: an unbiased
estimate of the full-set term, O(cw_batch²)); the reconstruction and label terms stay over all demos
(they are O(n)), and the final loss that picks the restart is the exact full-set loss. Sets of at
most `cw_batch` demos (driving's 16, robot-arm's 9, platforms' 27, polynomial-4's 82) train
full-batch, with no generator draw, exactly as before. The 128 is our choice (a common minibatch
size; we could not confirm the paper's batch size in the stored text).

Seed: the shared scheme (`pecan.stack`): one generator per restart draws the weight initialisation
and, on large sets, each step's Cramér–Wold minibatch; training is deterministic given the seed.
Schedule: the baselines' plateau loop (`pecan.baselines.base`), never fewer than `min_steps` steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from pecan.baselines.base import BaselineModel, ConfigDict, train_baseline
from pecan.baselines.cramer_wold import CramerWold
from pecan.network import mlp, run_mlp
from pecan.stack import ProgressFn, check_label_values

MODEL_TYPE = "segma"


@dataclass(frozen=True)
class SegmaConfig(ConfigDict):
    """SeGMA settings; network widths mirror PECAN's (encoder in→64→16→d, decoder d→16→64→in)."""

    n_tasks: int
    style_dim: int
    n_steps: int = 30  # trajectories are resampled to this many steps inside
    per_step_norm: bool = False  # standardise every step and dimension (else per dimension)
    hidden: tuple[int, ...] = (64, 16)
    lr: float = 3e-3
    max_steps: int = 4000
    min_steps: int = 600
    cw_weight: float = 1.0
    ce_weight: float = 1.0
    mean_init_radius: float = 3.0  # task means start evenly spaced at this radius (`initial_means`)
    recon_sum: bool = True  # reconstruction: squared error summed over features (else averaged)
    n_restarts: int = 2  # initialisations trained; the lowest final training loss is kept (as PECAN)
    cw_batch: int = 128  # Cramér–Wold minibatch on sets larger than this (module docstring); 0: full batch
    activation: str = "relu"  # hidden activation of encoder and decoder ("tanh": the authors' code)
    init: str = "torch"  # "torch" default layer init, or "xavier" (Xavier-uniform, zero bias: the authors')
    batch_size: int | None = None  # minibatch epochs (all terms on the batch); None: full batch
    collapse_restarts: int = 0  # extra restarts while every restart leaves a task empty (as PECAN's)

    def validate(self) -> None:
        self.validate_common()
        if self.cw_weight < 0 or self.ce_weight < 0:
            raise ValueError("the loss weights must be >= 0")
        if self.activation not in ("relu", "tanh", "elu"):
            raise ValueError(f"activation must be relu, tanh or elu; got {self.activation!r}")
        if int(self.cw_batch) != self.cw_batch or self.cw_batch == 1 or self.cw_batch < 0:
            raise ValueError(f"cw_batch must be 0 (full batch) or an integer >= 2; got {self.cw_batch!r}")


def cw_minibatch(n: int, batch: int, generator: torch.Generator) -> torch.Tensor | None:
    """Indices of one step's Cramér–Wold minibatch: `batch` of range(n) drawn without replacement by
    `generator`, or None (full batch, nothing drawn) when batch is 0 or n <= batch."""
    if batch == 0 or n <= batch:
        return None
    return torch.randperm(n, generator=generator)[:batch]


def initial_means(n_tasks: int, dim: int, radius: float) -> torch.Tensor:
    """Task means evenly spaced at `radius` around the origin: on a line for dim 1 (from -radius to
    radius), else on a circle in the first two latent dimensions.

    Well-separated starting means matter: the Cramér–Wold gradient vanishes for latents far from
    every component, and unit-variance components closer than ~4 overlap, so the masked
    cross-entropy alone separates them only slowly (measured on the driving set: randomly drawn
    means left some runs at ~0.86 task accuracy).
    """
    means = torch.zeros(n_tasks, dim)
    if n_tasks == 1:
        return means
    if dim == 1:
        means[:, 0] = torch.linspace(-radius, radius, n_tasks)
    else:
        angle = torch.arange(n_tasks) * (2 * torch.pi / n_tasks)
        means[:, 0], means[:, 1] = radius * torch.cos(angle), radius * torch.sin(angle)
    return means


class _SegmaNet(nn.Module):
    def __init__(self, cfg: SegmaConfig, flat_dim: int) -> None:
        super().__init__()
        self.encoder = mlp([flat_dim, *cfg.hidden, cfg.style_dim], cfg.activation)
        self.decoder = mlp([cfg.style_dim, *reversed(cfg.hidden), flat_dim], cfg.activation)
        self.means = nn.Parameter(initial_means(cfg.n_tasks, cfg.style_dim, cfg.mean_init_radius))

    def logits(self, z: torch.Tensor) -> torch.Tensor:
        """Log posterior over components up to a constant (unit variances, uniform priors)."""
        return -0.5 * ((z.unsqueeze(1) - self.means.unsqueeze(0)) ** 2).sum(-1)

    def loss(self, x: torch.Tensor, labels: torch.Tensor, cfg: SegmaConfig,
             cw_rows: torch.Tensor | None = None, cw: CramerWold | None = None,
             labelled: torch.Tensor | bool | None = None) -> torch.Tensor:
        """The SeGMA loss of the module docstring on features x with task labels (-1 = none); the
        Cramér–Wold term on all latents, or estimated from the rows `cw_rows` (`cw_minibatch`).
        A training loop may hand in what does not change between its steps: `cw`, the
        `CramerWold` of len(x) points, and `labelled`, `labelled_rows(labels)`."""
        z = run_mlp(self.encoder, x)  # `forward` of each layer: the same operations, no hook machinery
        sq = (run_mlp(self.decoder, z) - x) ** 2
        loss = sq.sum(1).mean() if cfg.recon_sum else sq.mean()
        if cfg.cw_weight:
            if cw is None:
                cw = CramerWold(len(z), z.shape[1])
            d2 = cw.full(z, self.means) if cw_rows is None else cw.sampled(z[cw_rows], self.means)
            loss = loss + cfg.cw_weight * torch.log(d2)
        if not cfg.ce_weight:
            return loss
        mask = labelled_rows(labels) if labelled is None else labelled
        if mask is True:  # every demo labelled: the mask would select all rows, in order
            return loss + cfg.ce_weight * F.cross_entropy(self.logits(z), labels)
        if mask is not False:
            loss = loss + cfg.ce_weight * F.cross_entropy(self.logits(z[mask]), labels[mask])
        return loss


def labelled_rows(labels: torch.Tensor) -> torch.Tensor | bool:
    """The rows the label term uses: True when every label is >= 0, False when none is, else the
    boolean mask labels >= 0."""
    mask = labels >= 0
    if bool(mask.all()):
        return True
    return mask if bool(mask.any()) else False


class SegmaModel(BaselineModel):
    """A trained SeGMA model with the `pecan.interface.StyleModel` methods."""

    family = MODEL_TYPE
    config_class = SegmaConfig
    net_class = _SegmaNet

    def _latents(self, trajectories: object) -> torch.Tensor:
        with torch.no_grad():
            return self.net.encoder(self._features(trajectories))

    def encode_tasks(self, trajectories: object) -> np.ndarray:
        """(N, T, D) -> (N,) the most probable mixture component of each latent."""
        with torch.no_grad():
            return self.net.logits(self._latents(trajectories)).argmax(1).numpy()

    def encode_styles(self, trajectories: object) -> np.ndarray:
        """(N, T, D) -> (N, style_dim): latent minus the mean of its component (not bounded)."""
        with torch.no_grad():
            z = self._latents(trajectories)
            task = self.net.logits(z).argmax(1)
            return (z - self.net.means[task]).numpy().astype(np.float64)

    def decode(self, z: np.ndarray, task: int | None = None) -> np.ndarray:
        """Style (style_dim,) -> (n_tasks, T, D), or (T, D) for `task`: decodes z + μ_task; a batch
        (M, style_dim) -> (M, n_tasks, T, D) or (M, T, D)."""
        return self._decoded(z, task, lambda zt, tasks: self.net.decoder(zt[:, None, :] + self.net.means[tasks][None]))

    def reconstruct(self, trajectories: object) -> np.ndarray:
        """(N, T, D) -> (N, T, D): each trajectory encoded and decoded in its latent task."""
        with torch.no_grad():
            return self._states(self.net.decoder(self._latents(trajectories)))

    @property
    def task_means(self) -> np.ndarray:
        """(n_tasks, style_dim) component means μ_t."""
        return self.net.means.detach().numpy().astype(np.float64)


def train_segma(
    trajectories: np.ndarray,
    task_labels: np.ndarray,
    cfg: SegmaConfig,
    seed: int = 0,
    progress: ProgressFn | None = None,
) -> SegmaModel:
    """Train SeGMA on (N, T, D) trajectories with task labels (N,) (-1 = unlabeled)."""
    cfg.validate()
    labels = torch.as_tensor(check_label_values(task_labels, len(trajectories), cfg.n_tasks, "task_labels"))
    full = (CramerWold(len(labels), cfg.style_dim), labelled_rows(labels))  # constant over the steps

    def loss(net: _SegmaNet, x: torch.Tensor, gen: torch.Generator, step: int,
             rows: torch.Tensor | None) -> torch.Tensor:
        if rows is None:
            return net.loss(x, labels, cfg, cw_minibatch(len(x), cfg.cw_batch, gen), *full)
        return net.loss(x, labels[rows], cfg, cw_minibatch(len(x), cfg.cw_batch, gen))

    return train_baseline(
        SegmaModel, MODEL_TYPE, trajectories, cfg, seed, loss,
        lambda net, x: net.loss(x, labels, cfg, None, *full),
        min_steps=cfg.min_steps, progress=progress,
        latent_tasks=lambda net, x: net.logits(run_mlp(net.encoder, x)).argmax(1),
    )
