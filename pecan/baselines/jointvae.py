"""Joint VAE (Dupont 2018, as used by Osa et al. 2020): continuous style latent + discrete task latent.

Unsupervised. The encoder gives a Gaussian posterior N(μ, σ²) over the style z ∈ R^d and a
categorical posterior q(c) over K tasks; training samples z by reparameterisation and c by a relaxed
(soft) Gumbel-softmax with temperature `temperature`. Loss per full batch, with Dupont's capacities:

    L = Σ_dims (x - dec(c, z))²  (mean over the batch, normalised states)
      + gamma * |KL(N(μ, σ²) || N(0, I)) - C_cont(step)|
      + gamma * |KL(q(c) || Uniform(K)) - C_disc(step)|

where each capacity C grows linearly from 0 to its maximum over `capacity_steps` optimiser steps
(the discrete one is capped at log K). Presets (see `jointvae_config`):
  low  — gamma = 1, C_cont → 20 nats: a loose constraint, favouring reconstruction;
  high — gamma = 30, C_cont → 5 nats (Dupont's MNIST setting): a tight, structured posterior,
         favouring disentangled latents.

Interface: `encode_tasks` = argmax q(c); `encode_styles` = the posterior mean μ (not bounded, not
squashed); `decode(z, task=t)` decodes the one-hot of t with z. Seed: the shared scheme
(`pecan.stack`): one generator per restart draws the initialisation and all sampling noise
(reparameterisation and Gumbel) of training. The restart kept is the one with the lowest loss
without noise (z = μ, c = softmax(logits / temperature), full capacities).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from pecan.baselines.base import BaselineModel, ConfigDict, check_positive, train_baseline
from pecan.network import mlp, run_mlp
from pecan.stack import ProgressFn

MODEL_TYPE = "jointvae"
PRESETS = ("low", "high")


@dataclass(frozen=True)
class JointVAEConfig(ConfigDict):
    """Joint VAE settings; widths mirror PECAN's (trunk in→64→16, heads →d/K; decoder (K+d)→16→64→in)."""

    n_tasks: int
    style_dim: int
    preset: str = "custom"
    n_steps: int = 30
    per_step_norm: bool = False  # standardise every step and dimension (else per dimension)
    hidden: tuple[int, ...] = (64, 16)
    lr: float = 3e-3
    max_steps: int = 3000
    capacity_steps: int = 1000
    gamma: float = 1.0
    cont_capacity: float = 20.0
    disc_capacity: float | None = None  # None: log K
    temperature: float = 0.67
    n_restarts: int = 2  # initialisations trained; the lowest final training loss is kept (as PECAN)
    collapse_restarts: int = 0  # extra restarts while every restart leaves a task empty (as PECAN's)
    batch_size: int | None = None  # minibatch epochs; None (or >= the set): full batch

    def validate(self) -> None:
        self.validate_common()
        check_positive("capacity_steps", self.capacity_steps)
        if self.gamma < 0 or self.temperature <= 0 or self.cont_capacity < 0:
            raise ValueError("temperature must be > 0; gamma and capacities >= 0")

    @property
    def disc_max(self) -> float:
        cap = math.log(self.n_tasks) if self.disc_capacity is None else self.disc_capacity
        return min(cap, math.log(self.n_tasks))


def jointvae_config(n_tasks: int, style_dim: int, preset: str = "low", **overrides: object) -> JointVAEConfig:
    """The `low` or `high` preset (module docstring), with optional field overrides."""
    if preset == "low":
        base = dict(gamma=1.0, cont_capacity=20.0)
    elif preset == "high":
        base = dict(gamma=30.0, cont_capacity=5.0)
    else:
        raise ValueError(f"unknown Joint VAE preset {preset!r}; valid presets: {', '.join(PRESETS)}")
    base.update(overrides)
    return JointVAEConfig(n_tasks=n_tasks, style_dim=style_dim, preset=preset, **base)


class _JointVAENet(nn.Module):
    def __init__(self, cfg: JointVAEConfig, flat_dim: int) -> None:
        super().__init__()
        self.trunk = mlp([flat_dim, *cfg.hidden], "relu")
        self.act = nn.ReLU()
        width = cfg.hidden[-1]
        self.mu = nn.Linear(width, cfg.style_dim)
        self.logvar = nn.Linear(width, cfg.style_dim)
        self.task_logits = nn.Linear(width, cfg.n_tasks)
        self.decoder = mlp([cfg.n_tasks + cfg.style_dim, *reversed(cfg.hidden), flat_dim], "relu")

    # layers run as their operations (`run_mlp`, `F.linear` on the layers' parameters), and
    # submodules read from `_modules`: the same operations without the module-call machinery and
    # `nn.Module.__getattr__`, a few per cent of a training step of these small networks
    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        mods = self._modules
        h = torch.relu(run_mlp(mods["trunk"], x))  # type: ignore[arg-type]
        heads = (mods["mu"]._parameters, mods["logvar"]._parameters, mods["task_logits"]._parameters)  # type: ignore[union-attr]
        return tuple(F.linear(h, p["weight"], p["bias"]) for p in heads)  # type: ignore[return-value]

    def decode(self, c: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        return run_mlp(self._modules["decoder"], torch.cat([c, z], dim=-1))  # type: ignore[arg-type]

    def loss(self, x: torch.Tensor, cfg: JointVAEConfig, ramp: float, generator: torch.Generator | None) -> torch.Tensor:
        """The loss of the module docstring at capacity fraction `ramp`; sampled with `generator`,
        or without noise (z = μ, c = softmax(logits / temperature)) when it is None."""
        mu, logvar, logits = self.encode(x)
        if generator is None:
            z, c = mu, (logits / cfg.temperature).softmax(1)
        else:
            z = mu + torch.randn(mu.shape, generator=generator) * (0.5 * logvar).exp()
            gumbel = -torch.empty_like(logits).exponential_(generator=generator).log()
            c = ((logits + gumbel) / cfg.temperature).softmax(1)
        recon = ((self.decode(c, z) - x) ** 2).sum(1).mean()
        kl_cont, kl_disc = _kl_terms(mu, logvar, logits)
        cap = (kl_cont - ramp * cfg.cont_capacity).abs() + (kl_disc - ramp * cfg.disc_max).abs()
        return recon + cfg.gamma * cap


class JointVAEModel(BaselineModel):
    """A trained Joint VAE with the `pecan.interface.StyleModel` methods."""

    family = MODEL_TYPE
    config_class = JointVAEConfig
    net_class = _JointVAENet

    def _posterior(self, trajectories: object) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        with torch.no_grad():
            return self.net.encode(self._features(trajectories))

    def encode_tasks(self, trajectories: object) -> np.ndarray:
        """(N, T, D) -> (N,) argmax of the categorical posterior."""
        return self._posterior(trajectories)[2].argmax(1).numpy()

    def encode_styles(self, trajectories: object) -> np.ndarray:
        """(N, T, D) -> (N, style_dim) posterior means (unbounded)."""
        return self._posterior(trajectories)[0].numpy().astype(np.float64)

    def decode(self, z: np.ndarray, task: int | None = None) -> np.ndarray:
        """Style (style_dim,) -> (n_tasks, T, D), or (T, D) for `task`; a batch (M, style_dim) ->
        (M, n_tasks, T, D) or (M, T, D)."""

        def run(zt: torch.Tensor, tasks: list[int]) -> torch.Tensor:
            onehot = F.one_hot(torch.as_tensor(tasks), self.n_tasks).float()
            m, k = len(zt), len(tasks)
            return self.net.decode(onehot.expand(m, k, -1), zt[:, None, :].expand(m, k, -1))

        return self._decoded(z, task, run)

    def reconstruct(self, trajectories: object) -> np.ndarray:
        """(N, T, D) -> (N, T, D): decode (argmax task, posterior mean) of each trajectory."""
        mu, _, logits = self._posterior(trajectories)
        with torch.no_grad():
            return self._states(self.net.decode(F.one_hot(logits.argmax(1), self.n_tasks).float(), mu))


def _kl_terms(mu: torch.Tensor, logvar: torch.Tensor, logits: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    kl_cont = 0.5 * (mu**2 + logvar.exp() - 1 - logvar).sum(1).mean()
    q = logits.softmax(1)
    kl_disc = (q * (logits.log_softmax(1) + math.log(logits.shape[1]))).sum(1).mean()
    return kl_cont, kl_disc


def train_jointvae(
    trajectories: np.ndarray,
    cfg: JointVAEConfig | None = None,
    seed: int = 0,
    preset: str | None = None,
    progress: ProgressFn | None = None,
    n_tasks: int | None = None,
    style_dim: int | None = None,
) -> JointVAEModel:
    """Train a Joint VAE on (N, T, D) trajectories (no labels).

    Give either a config, or a `preset` ("low"/"high") with `n_tasks` and `style_dim`.
    """
    if cfg is None:
        if preset is None or n_tasks is None or style_dim is None:
            raise ValueError("train_jointvae needs a cfg, or preset with n_tasks and style_dim")
        cfg = jointvae_config(n_tasks, style_dim, preset)
    elif preset is not None and preset != cfg.preset:
        cfg = jointvae_config(cfg.n_tasks, cfg.style_dim, preset)
    cfg.validate()
    method = f"jointvae-{cfg.preset}" if cfg.preset in PRESETS else MODEL_TYPE
    return train_baseline(
        JointVAEModel, method, trajectories, cfg, seed,
        lambda net, x, gen, step, rows=None: net.loss(x, cfg, min(1.0, step / cfg.capacity_steps), gen),
        lambda net, x: net.loss(x, cfg, 1.0, None),
        min_steps=min(cfg.capacity_steps, cfg.max_steps), progress=progress,
        latent_tasks=lambda net, x: net.encode(x)[2].argmax(1),
    )
