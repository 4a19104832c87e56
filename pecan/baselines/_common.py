"""Building blocks the baselines share: input coding, MLPs, the training loop and checkpoints.

Kept private to `pecan.baselines`: the public surface is `train_segma`, `train_jointvae` and the
model classes. Trajectories go in as (N, T, D) arrays of states; inside they are resampled to a fixed
number of steps, standardised per state dimension (statistics of the training set) and flattened.
"""

from __future__ import annotations

import dataclasses
import math
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, ClassVar, Iterator

import numpy as np
import torch
from torch import nn

from pecan.preprocessing import Normalizer, resample, validate_trajectories

CHECKPOINT_FORMAT = "pecan-baseline-checkpoint"
CHECKPOINT_VERSION = 1

ProgressFn = Callable[[int, int, float], None]


@dataclass(frozen=True)
class TrajectoryCodec:
    """Maps (N, T_in, D) states to flat normalised network inputs (N, n_steps * D) and back.

    per_step=False: one mean/std per state dimension; per_step=True: every resampled step and
    dimension standardised on its own (std floored at 1e-3 of the dimension's overall std, so steps
    where all demos agree, such as a common start, are not blown up).
    """

    n_steps: int
    input_length: int
    state_dim: int
    normalizer: Normalizer
    per_step: bool = False

    @classmethod
    def fit(cls, trajectories: np.ndarray, n_steps: int, per_step: bool = False) -> "TrajectoryCodec":
        """Fit the normaliser on the training trajectories resampled to `n_steps`."""
        arr = validate_trajectories(trajectories)
        res = resample(arr, n_steps)
        if per_step:
            floor = np.tile(np.maximum(1e-3 * res.reshape(-1, arr.shape[2]).std(0), 1e-8), n_steps)
            norm = Normalizer.fit(res.reshape(len(res), 1, -1), min_std=floor)
        else:
            norm = Normalizer.fit(res)
        return cls(n_steps, arr.shape[1], arr.shape[2], norm, per_step)

    @property
    def flat_dim(self) -> int:
        return self.n_steps * self.state_dim

    def encode(self, trajectories: object) -> torch.Tensor:
        """Validate, resample, normalise and flatten; raise ValueError on a wrong state dimension."""
        arr = validate_trajectories(trajectories)
        if arr.shape[2] != self.state_dim:
            raise ValueError(
                f"trajectories have {arr.shape[2]} state dimensions; the model was trained on "
                f"{self.state_dim}"
            )
        res = resample(arr, self.n_steps)
        if self.per_step:
            flat = self.normalizer.transform(res.reshape(len(arr), -1))
        else:
            flat = self.normalizer.transform(res).reshape(len(arr), -1)
        return torch.as_tensor(flat, dtype=torch.float32)

    def decode(self, flat: torch.Tensor) -> np.ndarray:
        """Network outputs (N, n_steps * D) -> (N, input_length, D) states in input units."""
        arr = flat.detach().cpu().numpy().astype(np.float64).reshape(-1, self.flat_dim)
        if self.per_step:
            states = self.normalizer.inverse(arr).reshape(-1, self.n_steps, self.state_dim)
        else:
            states = self.normalizer.inverse(arr.reshape(-1, self.n_steps, self.state_dim))
        return resample(states, self.input_length)

    def to_dict(self) -> dict:
        return {
            "n_steps": self.n_steps,
            "input_length": self.input_length,
            "state_dim": self.state_dim,
            "normalizer": self.normalizer.to_dict(),
            "per_step": self.per_step,
        }

    @classmethod
    def from_dict(cls, data: dict) -> "TrajectoryCodec":
        return cls(
            int(data["n_steps"]),
            int(data["input_length"]),
            int(data["state_dim"]),
            Normalizer.from_dict(data["normalizer"]),
            bool(data.get("per_step", False)),
        )


def mlp(sizes: list[int]) -> nn.Sequential:
    """Fully connected layers of the given widths with ReLU between them and a linear output."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def check_positive(name: str, value: int) -> None:
    """Raise ValueError unless `value` is an integer >= 1."""
    if int(value) != value or value < 1:
        raise ValueError(f"{name} must be an integer >= 1; got {value!r}")


def check_labels(labels: object, n: int, n_classes: int, name: str = "labels") -> np.ndarray:
    """Return `labels` as an int array (n,) with values in -1..n_classes-1, or raise ValueError."""
    arr = np.asarray(labels)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},) to match the trajectories; got {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.equal(np.mod(arr, 1), 0)):
            raise ValueError(f"{name} must be integers (-1 = unlabeled)")
    arr = arr.astype(np.int64)
    bad = (arr < -1) | (arr >= n_classes)
    if bad.any():
        raise ValueError(
            f"{name} must lie in -1..{n_classes - 1} (-1 = unlabeled); got {sorted(set(arr[bad]))}"
        )
    return arr


@dataclass(frozen=True)
class LoopSettings:
    """Full-batch Adam with a plateau schedule and early stopping (the same scheme as PECAN's).

    Every `window` steps the mean loss of the window is compared with the best so far. After
    `patience` windows without an improvement of more than `tol` (absolute: the losses hold log
    terms and can be negative, so a relative test would depend on their offset) the learning rate
    is multiplied by `lr_decay`; after `max_lr_drops` drops training stops. Never before
    `min_steps`; at most `max_steps`.
    """

    lr: float
    max_steps: int
    min_steps: int
    window: int = 50
    patience: int = 3
    tol: float = 1e-2
    lr_decay: float = 0.3
    max_lr_drops: int = 2


def train_loop(
    params: list[nn.Parameter],
    step_loss: Callable[[int], torch.Tensor],
    settings: LoopSettings,
    progress: ProgressFn | None = None,
) -> tuple[int, float]:
    """Minimise `step_loss(step)` with Adam; return (steps run, mean loss of the last window)."""
    opt = torch.optim.Adam(params, lr=settings.lr, foreach=True)  # same numbers, ~30 % faster on CPU
    best, stale, drops, window_sum, last = math.inf, 0, 0, 0.0, math.nan
    step = 0
    for step in range(1, settings.max_steps + 1):
        opt.zero_grad(set_to_none=True)
        loss = step_loss(step)
        if not torch.isfinite(loss):
            raise FloatingPointError(f"training loss became {loss.item()} at step {step}")
        loss.backward()
        opt.step()
        window_sum += float(loss.detach())
        if step % settings.window:
            continue
        last, window_sum = window_sum / settings.window, 0.0
        if progress is not None:
            progress(step, settings.max_steps, last)
        if last < best - settings.tol:
            best, stale = last, 0
            continue
        stale += 1
        if step < settings.min_steps or stale < settings.patience:
            continue
        if drops >= settings.max_lr_drops:
            break
        drops, stale = drops + 1, 0
        for group in opt.param_groups:
            group["lr"] *= settings.lr_decay
    return step, last


def read_torch_dict(path: str | Path) -> dict:
    """Load a torch checkpoint file as a dict (no pickled code); ValueError naming the file if not."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"checkpoint {path} does not exist")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for corrupt files
        raise ValueError(f"checkpoint {path} could not be read ({type(exc).__name__}: {exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"checkpoint {path} holds a {type(data).__name__}, not a checkpoint dict")
    return data


def restart_seeds(seed: int, n_restarts: int) -> list[int]:
    """Seeds of the restarts: `seed` itself first (so one restart is just `seed`), then derived ones."""
    extra = np.random.SeedSequence(int(seed)).generate_state(max(n_restarts - 1, 0), dtype=np.uint32)
    return [int(seed), *(int(s) for s in extra)]


def best_restart(fit: Callable[[int], tuple[nn.Module, int, float]], seed: int, n_restarts: int) -> tuple[nn.Module, dict]:
    """Run `fit(restart_seed) -> (net, steps, final_loss)` per restart; keep the lowest final loss.

    Selection uses the training loss only (no labels beyond the method's own, no evaluation data),
    as PECAN's restarts do.
    """
    check_positive("n_restarts", n_restarts)
    best: tuple[nn.Module, int, float] | None = None
    losses = []
    for s in restart_seeds(seed, n_restarts):
        net, steps, final = fit(s)
        losses.append(final)
        if best is None or final < best[2]:
            best = (net, steps, final)
    net, steps, final = best
    return net, {"steps": steps, "final_loss": final, "seed": int(seed), "restart_losses": losses}


def save_checkpoint(path: str | Path, model_type: str, payload: dict) -> None:
    """Write a versioned checkpoint: format tag, version, model type and the model's payload."""
    data = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "model_type": model_type}
    data.update(payload)
    torch.save(data, Path(path))


def read_checkpoint_header(path: str | Path) -> dict:
    """Load a baseline checkpoint file and check its format tag and version (ValueError if not)."""
    data = read_torch_dict(path)
    if data.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a baseline checkpoint (no '{CHECKPOINT_FORMAT}' tag)")
    if data.get("version") != CHECKPOINT_VERSION:
        raise ValueError(
            f"checkpoint {path} has format version {data.get('version')}; this code reads "
            f"version {CHECKPOINT_VERSION}"
        )
    return data


def load_checkpoint(path: str | Path, model_type: str) -> dict:
    """Like `read_checkpoint_header`, also requiring the given model type."""
    data = read_checkpoint_header(path)
    if data.get("model_type") != model_type:
        raise ValueError(
            f"checkpoint {path} holds a '{data.get('model_type')}' model, not '{model_type}'"
        )
    return data


def load_state(module: nn.Module, state: dict, path: str | Path) -> None:
    """Load weights, turning a shape mismatch into a ValueError naming the file."""
    try:
        module.load_state_dict(state)
    except RuntimeError as exc:
        raise ValueError(f"checkpoint {path} does not match the model's shapes: {exc}") from exc


@contextmanager
def seeded(seed: int, num_threads: int | None = 1) -> Iterator[None]:
    """Run a training block with torch's CPU RNG seeded to `seed` and `num_threads` intra-op threads.

    Inside, the seed fixes the weight initialisation and every sampling noise of training; the
    caller's RNG state and thread count are restored after. One thread is the fastest for these tiny
    networks (and by far the fastest on a loaded machine); None leaves torch's setting alone.
    """
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer; got {seed!r}")
    old_threads = torch.get_num_threads()
    if num_threads is not None:
        torch.set_num_threads(int(num_threads))
    try:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(seed))
            yield
    finally:
        torch.set_num_threads(old_threads)


def style_tensor(z: np.ndarray, style_dim: int) -> torch.Tensor:
    """One style (style_dim,) as a (1, style_dim) float tensor; ValueError if not finite or wrong size."""
    arr = np.asarray(z, dtype=np.float64).reshape(-1)
    if arr.shape != (style_dim,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"z must be {style_dim} finite numbers; got {np.asarray(z).tolist()}")
    return torch.as_tensor(arr, dtype=torch.float32)[None]


def task_index(task: int, n_tasks: int) -> int:
    """`task` as an int in 0..n_tasks-1, or ValueError."""
    if isinstance(task, bool) or int(task) != task or not 0 <= task < n_tasks:
        raise ValueError(f"task must be an integer in 0..{n_tasks - 1}; got {task!r}")
    return int(task)


class ConfigDict:
    """Checks and to_dict / from_dict shared by the baselines' frozen config dataclasses."""

    def validate_common(self) -> None:
        """The fields every baseline config has: sizes >= 1, n_steps >= 2, lr > 0."""
        for name in ("n_tasks", "style_dim", "max_steps", "n_restarts"):
            check_positive(name, getattr(self, name))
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


class BaselineModel:
    """What the baseline models share: attributes, save and load (set the three class attributes)."""

    model_type: ClassVar[str]
    config_class: ClassVar[type]
    net_class: ClassVar[type]

    def __init__(self, cfg: Any, codec: TrajectoryCodec, net: nn.Module, info: dict | None = None) -> None:
        self.config = cfg
        self.codec = codec
        self.net = net.eval()
        self.n_tasks = cfg.n_tasks
        self.style_dim = cfg.style_dim
        self.info = dict(info or {})

    def save(self, path: str | Path) -> None:
        """Write a versioned checkpoint: config, normaliser, weights and training info."""
        save_checkpoint(path, self.model_type, {
            "config": self.config.to_dict(),
            "codec": self.codec.to_dict(),
            "state_dict": self.net.state_dict(),
            "info": self.info,
        })

    @classmethod
    def load(cls, path: str | Path) -> Any:
        """Read a checkpoint written by `save`; ValueError naming the file on any mismatch."""
        data = load_checkpoint(path, cls.model_type)
        cfg = cls.config_class.from_dict(data["config"])
        codec = TrajectoryCodec.from_dict(data["codec"])
        net = cls.net_class(cfg, codec.flat_dim)
        load_state(net, data["state_dict"], path)
        return cls(cfg, codec, net, data.get("info"))
