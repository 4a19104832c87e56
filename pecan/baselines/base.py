"""What the baselines add to the shared stack (`pecan.stack`, `pecan.base`): their configs' common
fields and checks, their model base, and their training recipe.

A baseline trains like PECAN: the one `TrajectoryCodec` (states resampled to `n_steps`, one
mean/std per state dimension, or per step and dimension with `per_step_norm`), the one seeding
scheme and restart driver, and the one plateau loop with the baselines' schedule (`SCHEDULE`: the
mean loss of every 50 steps must improve by 0.01 in absolute terms, since their losses hold log
terms; 3 such windows without improvement cut the learning rate by 0.3, the third plateau stops).
A baseline adds only its network (`net_class`) and its loss.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import torch
from torch import nn

from pecan.base import MethodModel
from pecan.codec import TrajectoryCodec
from pecan.network import init_linear_layers
from pecan.stack import (
    PlateauSchedule, ProgressFn, TrainingInfo, default_init, descend, plateau_descent, train_restarts,
)

# The baselines' plateau schedule (lr, max_steps and min_steps come from each config).
SCHEDULE = dict(window=50, patience=3, abs_tol=1e-2, lr_decay=0.3, max_lr_drops=2)


def check_positive(name: str, value: int) -> None:
    """Raise ValueError unless `value` is an integer >= 1."""
    if int(value) != value or value < 1:
        raise ValueError(f"{name} must be an integer >= 1; got {value!r}")


class ConfigDict:
    """Checks and to_dict / from_dict shared by the baselines' frozen config dataclasses."""

    def validate_common(self) -> None:
        """The fields every baseline config has: sizes >= 1, n_steps >= 2, lr > 0."""
        for name in ("n_tasks", "style_dim", "max_steps", "n_restarts"):
            check_positive(name, getattr(self, name))
        if getattr(self, "batch_size", None) is not None:
            check_positive("batch_size", self.batch_size)  # type: ignore[attr-defined]
        if int(getattr(self, "collapse_restarts", 0)) != getattr(self, "collapse_restarts", 0) or \
                getattr(self, "collapse_restarts", 0) < 0:
            raise ValueError(f"collapse_restarts must be an integer >= 0; got {self.collapse_restarts!r}")  # type: ignore[attr-defined]
        if getattr(self, "init", "torch") not in ("torch", "xavier"):
            raise ValueError(f"init must be 'torch' or 'xavier'; got {self.init!r}")  # type: ignore[attr-defined]
        if self.n_steps < 2:  # type: ignore[attr-defined]
            raise ValueError(f"n_steps must be >= 2; got {self.n_steps}")  # type: ignore[attr-defined]
        if not self.lr > 0:  # type: ignore[attr-defined]
            raise ValueError(f"lr must be > 0; got {self.lr}")  # type: ignore[attr-defined]

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)  # type: ignore[call-overload]
        d["hidden"] = list(d["hidden"])
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Any:
        data = dict(data)
        data["hidden"] = tuple(data["hidden"])
        return cls(**data)


class BaselineModel(MethodModel):
    """A trained baseline: set `family`, `config_class` and `net_class(cfg, n_features)`."""

    config_class: ClassVar[type]
    net_class: ClassVar[type]

    @property
    def model_type(self) -> str:
        """The checkpoint family ("segma", "jointvae"), under the name the study's sidecars use."""
        return self.family

    @classmethod
    def from_checkpoint(cls, payload: dict[str, Any], path: Path) -> "BaselineModel":
        from pecan.checkpoint import CheckpointError, load_weights

        try:
            cfg = cls.config_class.from_dict(payload["config"])
            codec = TrajectoryCodec.from_dict(payload["codec"])
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(f"{path}: invalid config or normaliser ({exc})") from exc
        net = load_weights(_built(cls.net_class, cfg, codec.n_features), payload["state_dict"], path)
        return cls(net, cfg, codec, str(payload.get("method") or cls.family), TrainingInfo.from_dict(payload.get("info")))


def _built(net_class: type, cfg: Any, n_features: int) -> nn.Module:
    """The network, constructed without touching torch's global RNG (weights are set after)."""
    with torch.random.fork_rng(devices=[]):
        return net_class(cfg, n_features)


def train_baseline(
    model_class: type[BaselineModel],
    method: str,
    trajectories: object,
    cfg: Any,
    seed: int,
    loss: Callable[..., torch.Tensor],
    final_loss: Callable[[nn.Module, torch.Tensor], torch.Tensor],
    min_steps: int,
    progress: ProgressFn | None = None,
    latent_tasks: Callable[[nn.Module, torch.Tensor], torch.Tensor] | None = None,
) -> BaselineModel:
    """Fit the codec, train `cfg.n_restarts` restarts of `model_class.net_class` (torch's default
    layer initialisation, or Xavier-uniform weights and zero biases with `cfg.init == "xavier"`,
    drawn from the restart's generator) minimising `loss(net, x, generator, step, rows)` under
    `SCHEDULE`, keep the lowest `final_loss(net, x)` (the loss without sampling noise).

    With `cfg.batch_size` (smaller than the training set) an epoch is one pass over shuffled
    minibatches (the restart's generator draws the order), `loss` given the batch's features and
    their rows; else one full-batch step with rows None. With `cfg.collapse_restarts` > 0 and
    `latent_tasks(net, x)` (each demo's latent task), a restart that uses every latent task beats
    one that does not, and while none does up to that many more are trained (the rule PECAN's
    restarts follow, `pecan.stack.train_restarts`)."""
    started = time.perf_counter()
    codec = TrajectoryCodec.fit(trajectories, cfg.n_steps, "states", "step" if cfg.per_step_norm else "dim")
    x = torch.from_numpy(codec.features(trajectories))
    n = x.shape[0]
    schedule = PlateauSchedule(lr=cfg.lr, max_steps=cfg.max_steps, min_steps=min_steps, **SCHEDULE)
    batch = getattr(cfg, "batch_size", None)
    minibatch = batch is not None and batch < n

    def build(gen: torch.Generator) -> nn.Module:
        net = _built(model_class.net_class, cfg, codec.n_features)
        if getattr(cfg, "init", "torch") == "xavier":
            init_linear_layers(net, gen)
        else:
            default_init(net, gen)
        return net

    def fit(net: nn.Module, gen: torch.Generator, report: Callable[[float], None]) -> int:
        def epoch(step: int, opt: torch.optim.Optimizer) -> float:
            if not minibatch:
                value = loss(net, x, gen, step, None)
                descend(opt, value)
                return float(value.detach())
            total = 0.0
            for rows in torch.randperm(n, generator=gen).split(int(batch)):
                value = loss(net, x[rows], gen, step, rows)
                descend(opt, value)
                total += float(value.detach()) * len(rows) / n
            return total

        return plateau_descent(net.parameters(), schedule, epoch, report)

    def score(net: nn.Module) -> tuple[torch.Tensor, float, float]:
        return final_loss(net, x), math.nan, math.nan

    n_tasks = int(cfg.n_tasks)
    extra = int(getattr(cfg, "collapse_restarts", 0)) if latent_tasks is not None and n >= n_tasks else 0

    def uses_every_task(net: nn.Module) -> bool:
        with torch.no_grad():
            return len(torch.unique(latent_tasks(net, x))) == n_tasks

    best = train_restarts(seed, cfg.n_restarts, cfg.max_steps, build, fit, score, progress,
                          acceptable=uses_every_task if extra else None, extra_restarts=extra)
    info = dataclasses.replace(best.info, seconds=time.perf_counter() - started)
    return model_class(best.net, cfg, codec, method, info)
