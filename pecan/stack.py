"""What every method in `pecan` trains with: one seeding scheme, one plateau training loop, one
restart driver and one label check (PECAN, its ablations, SeGMA and Joint VAE).

A method adds only its networks and losses: `build(generator)` makes and initialises a network,
`epoch(step, optimizer)` takes that step's optimiser steps and returns its training loss, and
`score(net)` gives the final training loss (no sampling noise) that picks the best restart.

Seeding: one integer `seed` gives, through `numpy.random.SeedSequence(seed)`, one 63-bit seed per
restart and from it one `torch.Generator` (`restart_generators`); that generator draws everything
random in the restart (weights, sampling noise, minibatch order). Torch's and numpy's global RNGs are
neither used nor changed by training, so the same data, config and seed give the same weights.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn

ProgressFn = Callable[[int, int, float], None]

# How many progress calls a training run makes at most (plus the final one).
PROGRESS_CALLS = 200


# ------------------------------------------------------------------ seeding
def check_seed(seed: object) -> int:
    """`seed` as an int, or ValueError unless it is a non-negative integer (not a bool)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int; got {seed!r}")
    return int(seed)


def restart_generators(seed: int, n_restarts: int) -> list[torch.Generator]:
    """One `torch.Generator` per restart, seeded from `SeedSequence(seed)` (module docstring)."""
    seeds = np.random.SeedSequence(check_seed(seed)).generate_state(n_restarts, dtype=np.uint64)
    return [torch.Generator().manual_seed(int(s) & 0x7FFF_FFFF_FFFF_FFFF) for s in seeds]


@contextlib.contextmanager
def torch_threads(num_threads: int | None) -> Iterator[None]:
    """Run a block on `num_threads` torch intra-op threads (None: leave the setting), then restore
    the caller's setting. One thread is the fastest for these tiny networks."""
    old = torch.get_num_threads()
    if num_threads is not None:
        torch.set_num_threads(int(num_threads))
    try:
        yield
    finally:
        torch.set_num_threads(old)


def default_init(module: nn.Module, generator: torch.Generator) -> None:
    """torch's default `nn.Linear` initialisation (weights and biases uniform in ±1/sqrt(fan_in)),
    drawn from `generator` instead of the global RNG."""
    with torch.no_grad():
        for layer in module.modules():
            if isinstance(layer, nn.Linear):
                bound = 1.0 / math.sqrt(layer.weight.shape[1])
                layer.weight.uniform_(-bound, bound, generator=generator)
                layer.bias.uniform_(-bound, bound, generator=generator)


# ------------------------------------------------------------------ the plateau training loop
@dataclass(frozen=True)
class PlateauSchedule:
    """Adam with a plateau schedule and early stopping.

    Every `window` epochs the mean loss of the window is compared with the best so far; it improves
    when below best·(1 − rel_tol) − abs_tol (for a negative best, best·(1 + rel_tol) − abs_tol: the
    baselines' losses hold log terms). After `patience` windows without improvement (and not before
    epoch `min_steps`) the learning rate is multiplied by `lr_decay`; at the next plateau after
    `max_lr_drops` drops training stops. At most `max_steps` epochs.
    """

    lr: float
    max_steps: int
    patience: int
    lr_decay: float
    max_lr_drops: int
    rel_tol: float = 0.0
    abs_tol: float = 0.0
    window: int = 1
    min_steps: int = 0

    def improves(self, loss: float, best: float) -> bool:
        scaled = best * (1.0 - self.rel_tol) if best >= 0 else best * (1.0 + self.rel_tol)
        return loss < scaled - self.abs_tol


class LeanAdam:
    """Adam with torch's defaults (betas 0.9/0.999, eps 1e-8, no weight decay) through torch's fused
    CPU kernel, without `torch.optim.Adam`'s per-step Python work: ~0.3 ms CPU a step for PECAN's
    20 small tensors (a fifth of a training step) against ~0.03 ms here, mostly by keeping the
    step counts in one tensor (one add instead of a foreach add over 20 scalars). It makes the
    very kernel call `torch.optim.Adam(params, lr, fused=True)` makes, so the numbers are the same
    bit for bit (tested); a parameter without a gradient in a step is skipped and keeps its own
    step count, as there. Nor does its first step import `torch._dynamo` (the first
    `torch.optim` step of a process costs ~1.7 s CPU for that). Provides `zero_grad`, `step` and
    `param_groups[0]["lr"]`.
    """

    def __init__(self, params: Iterable[nn.Parameter], lr: float) -> None:
        self.params = list(params)
        self.param_groups = [{"lr": float(lr)}]
        self._exp_avg = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in self.params]
        self._exp_avg_sq = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in self.params]
        self._counts = torch.zeros(len(self.params), dtype=torch.float32)  # steps taken, per parameter
        self._steps = list(self._counts.unbind())  # 0-d views, the kernel's per-parameter step

    def zero_grad(self, set_to_none: bool = True) -> None:
        """Clear the gradients (to None, so a step sees which parameters got one)."""
        for p in self.params:
            p.grad = None

    def step(self, grads: Sequence[torch.Tensor | None] | None = None) -> None:
        """One Adam update of the parameters that have a gradient: `grads` (one per parameter, None
        where a parameter got none) if given, else each parameter's `.grad`."""
        grads = [p.grad for p in self.params] if grads is None else list(grads)
        if all(g is not None for g in grads):
            keep = range(len(grads))
            self._counts.add_(1)
        else:
            keep = [i for i, g in enumerate(grads) if g is not None]
            if not keep:
                return
            self._counts[torch.as_tensor(keep)] += 1
        with torch.no_grad():
            torch._fused_adam_(
                [self.params[i] for i in keep], [grads[i] for i in keep], [self._exp_avg[i] for i in keep],
                [self._exp_avg_sq[i] for i in keep], [], [self._steps[i] for i in keep],
                amsgrad=False, lr=self.param_groups[0]["lr"], beta1=0.9, beta2=0.999, weight_decay=0.0,
                eps=1e-8, maximize=False, grad_scale=None, found_inf=None)


def descend(optimizer: "LeanAdam | torch.optim.Optimizer", loss: torch.Tensor) -> None:
    """One optimiser step on `loss`. A `LeanAdam` is handed the gradients `torch.autograd.grad`
    returns (the same numbers without the graph's gradient-accumulation nodes, ~4 % of a PECAN
    step; the parameters' `.grad` is not touched); any other optimiser clears `.grad`, runs
    `backward` and steps."""
    if isinstance(optimizer, LeanAdam):
        params = optimizer.params
        if all(p.requires_grad for p in params):
            optimizer.step(torch.autograd.grad(loss, params, allow_unused=True))
        else:  # frozen parameters get no gradient (autograd.grad refuses them)
            trainable = [i for i, p in enumerate(params) if p.requires_grad]
            found = torch.autograd.grad(loss, [params[i] for i in trainable], allow_unused=True)
            grads: list[torch.Tensor | None] = [None] * len(params)
            for i, g in zip(trainable, found):
                grads[i] = g
            optimizer.step(grads)
        return
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()


class Plateau:
    """`PlateauSchedule`'s rule for one training run, fed one epoch loss at a time: `update(loss)`
    says whether to go on, to cut the learning rate now, or to stop (the plateau after the last
    cut, or a non-finite loss: the run has diverged). `plateau_descent` runs one network by it;
    `pecan.batched` runs several restarts side by side, each by its own."""

    GO, DROP, STOP = "go", "drop", "stop"

    def __init__(self, schedule: PlateauSchedule) -> None:
        self.schedule = schedule
        self.best, self.stale, self.drops, self.window_sum = math.inf, 0, 0, 0.0

    def update(self, step: int, loss: float) -> str:
        """The verdict after epoch `step` (1-based) with training loss `loss`."""
        sched = self.schedule
        if not math.isfinite(loss):
            return self.STOP
        self.window_sum += loss
        if step % sched.window:
            return self.GO
        mean, self.window_sum = self.window_sum / sched.window, 0.0
        if sched.improves(mean, self.best):
            self.best, self.stale = mean, 0
            return self.GO
        self.stale += 1
        if step < sched.min_steps or self.stale < sched.patience:
            return self.GO
        if self.drops >= sched.max_lr_drops:
            return self.STOP
        self.drops, self.stale = self.drops + 1, 0
        return self.DROP


def plateau_descent(
    params: Iterable[nn.Parameter],
    schedule: PlateauSchedule,
    epoch: Callable[[int, torch.optim.Optimizer], float],
    report: Callable[[float], None] | None = None,
) -> int:
    """Run `epoch(step, optimizer) -> loss` (it takes its own optimiser steps, `descend`) under
    `schedule` (`Plateau`); `report(loss)` after every finite epoch. Stops at the first non-finite
    epoch loss (the restart has diverged; `train_restarts` then drops it). Returns the number of
    epochs run."""
    opt = LeanAdam(params, schedule.lr)
    plateau = Plateau(schedule)
    step = 0
    for step in range(1, schedule.max_steps + 1):
        loss = epoch(step, opt)
        if report is not None and math.isfinite(loss):
            report(loss)
        verdict = plateau.update(step, loss)
        if verdict == Plateau.STOP:
            break
        if verdict == Plateau.DROP:
            for group in opt.param_groups:
                group["lr"] *= schedule.lr_decay
    return step


# ------------------------------------------------------------------ restarts
@dataclass
class TrainingInfo:
    """What training did: steps and final loss of the chosen restart, and of every restart."""

    steps: int = 0
    final_loss: float = float("nan")
    recon_loss: float = float("nan")
    ce_loss: float = float("nan")
    restart: int = 0  # the chosen restart's generator index (`restart_generators`)
    restart_losses: list[float] = field(default_factory=list)  # every restart trained, in order
    seconds: float = 0.0
    separation: float = float("nan")  # PECAN: k-means groups' separation ratio (pecan.clusters)
    alignment: float = float("nan")  # PECAN: label alignment between the groups (pecan.clusters)

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> "TrainingInfo":
        """Inverse of `to_dict`; keys it does not know (older files' "seed") are dropped."""
        return cls(**{k: v for k, v in (data or {}).items() if k in cls.__dataclass_fields__})


@dataclass
class Restarts:
    """The best restart's network and what the restarts did."""

    net: nn.Module
    info: TrainingInfo


def train_restarts(
    seed: int,
    n_restarts: int,
    max_steps: int,
    build: Callable[[torch.Generator], nn.Module],
    fit: Callable[[nn.Module, torch.Generator, Callable[[float], None]], int],
    score: Callable[[nn.Module], tuple[float, float, float]],
    progress: ProgressFn | None = None,
    num_threads: int | None = 1,
    acceptable: Callable[[nn.Module], bool] | None = None,
    extra_restarts: int = 0,
    build_extra: Callable[[torch.Generator], nn.Module] | None = None,
    check_winner: Callable[[nn.Module], bool] | None = None,
    build_challenger: Callable[[torch.Generator], nn.Module] | None = None,
    fit_together: Callable[[list[nn.Module], list[torch.Generator], Callable[[float], None]], list[int]] | None = None,
) -> Restarts:
    """Train `n_restarts` initialisations and keep the one with the lowest final training loss.

    With `acceptable` (a test of a trained network, e.g. "uses every latent task"), a restart that
    passes beats one that fails whatever their losses, and while none has passed up to
    `extra_restarts` more are trained, one at a time (generators n_restarts, n_restarts + 1, ...
    of the same seed: the first n_restarts restarts are those of a call without them). With
    `build_extra`, those extra restarts are built by it instead of `build` (e.g. a start that avoids
    what made the first ones fail).

    With `check_winner` (a second test, e.g. "its latent tasks partition the demos as the task
    groups do"), a chosen restart that fails it faces one challenger: one more restart, built by
    `build_challenger` (default `build`) with generator n_restarts + extra_restarts of the seed
    (whether or not the extra restarts ran), that competes on the same terms (passing `acceptable`
    first, then the lower loss). A winner that passes is returned as without the test.

    Per restart r (generator r of `restart_generators(seed, n_restarts)`): `net = build(gen)`,
    `steps = fit(net, gen, report)` (usually `plateau_descent`), then `score(net)` -> (loss,
    reconstruction term, label term) without sampling noise. Restarts whose loss is not finite are
    dropped; RuntimeError if all are. progress(step, total, loss): up to `PROGRESS_CALLS` times and
    once at the end with step == total = n_restarts * max_steps (early stopping jumps ahead).

    With `fit_together(nets, generators, report) -> steps`, the first `n_restarts` networks are
    built first (in order, each by its own generator) and trained side by side by it
    (`pecan.batched`), `report` called once per restart and epoch; they are then scored and
    compared in order exactly as above, and the extra restarts and the challenger go through `fit`.
    """
    if extra_restarts < 0:
        raise ValueError(f"extra_restarts must be >= 0; got {extra_restarts}")
    if acceptable is None:
        extra_restarts = 0
    total_steps = n_restarts * max_steps
    every = max(1, total_steps // PROGRESS_CALLS)
    best: tuple[nn.Module, float, float, float, int, int] | None = None
    best_passed = False
    losses: list[float] = []
    generators = restart_generators(seed, n_restarts + extra_restarts + (check_winner is not None))
    challenger = n_restarts + extra_restarts  # the index of the challenger's generator
    with torch_threads(num_threads):
        together: dict[int, tuple[nn.Module, int]] = {}
        if fit_together is not None and n_restarts > 0:
            first = [build(gen) for gen in generators[:n_restarts]]
            counter = {"step": 0}

            def report_together(loss: float) -> None:
                counter["step"] += 1
                if progress is not None and counter["step"] % every == 0:
                    progress(counter["step"], total_steps, loss)

            together = dict(enumerate(zip(first, fit_together(first, generators[:n_restarts], report_together))))
        for r, gen in enumerate(generators):
            if challenger > r >= n_restarts and best_passed:
                continue  # the extra restarts are not needed
            if r == challenger and (best is None or bool(check_winner(best[0]))):
                break  # no challenger: nothing chosen yet (all diverged) or the winner passes
            if r in together:
                net, steps = together[r]
            else:
                if r == challenger:
                    net = (build_challenger or build)(gen)
                else:
                    net = build(gen) if r < n_restarts or build_extra is None else build_extra(gen)
                counter = {"step": r * max_steps}

                def report(loss: float, extra: bool = r >= n_restarts) -> None:
                    counter["step"] += 1  # an extra restart's steps are past the announced total: not shown
                    if progress is not None and not extra and counter["step"] % every == 0:
                        progress(counter["step"], total_steps, loss)

                steps = fit(net, gen, report)
            with torch.no_grad():
                loss, recon, label = (float(v) for v in score(net))
            losses.append(loss)
            if not math.isfinite(loss):
                continue
            passed = acceptable is None or bool(acceptable(net))
            if best is None or (passed, -loss) > (best_passed, -best[1]):
                best, best_passed = (net, loss, recon, label, r, steps), passed
    if best is None:
        raise RuntimeError(f"training diverged in every restart (losses {losses}); lower the learning rate")
    if progress is not None:
        progress(total_steps, total_steps, best[1])
    net, loss, recon, label, r, steps = best
    return Restarts(net, TrainingInfo(steps=steps, final_loss=loss, recon_loss=recon, ce_loss=label,
                                      restart=r, restart_losses=losses))


# ------------------------------------------------------------------ labels
def check_label_values(labels: object, n: int, n_classes: int | None = None, name: str = "labels") -> np.ndarray:
    """`labels` as an int64 array (n,) of -1 (unlabeled) or 0..n_classes-1 (any >= 0 when
    n_classes is None); ValueError naming `name` and the bad values otherwise."""
    if labels is None:
        raise ValueError(f"{name} are required (an int array, -1 = unlabeled)")
    arr = np.asarray(labels)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},) (one per trajectory); got {arr.shape}")
    if arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise ValueError(f"{name} must be integers (-1 = unlabeled); got non-integer values")
    elif arr.dtype.kind not in "iu":
        raise ValueError(f"{name} must be integers (-1 = unlabeled); got dtype {arr.dtype}")
    arr = arr.astype(np.int64)
    if np.any(arr < -1):
        raise ValueError(f"{name} must be -1 (unlabeled) or >= 0; got {sorted(set(arr[arr < -1].tolist()))}")
    if n_classes is not None and np.any(arr >= n_classes):
        raise ValueError(
            f"{name} out of range: {n_classes} classes allow 0..{n_classes - 1}; got "
            f"{sorted(set(arr[arr >= n_classes].tolist()))}"
        )
    return arr
