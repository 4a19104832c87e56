"""Planar reach: a synthetic environment family held out from every default (docs/heldout.md).

A point moves in the plane from a task's start to its goal (positions in m, one step = 0.1 s).
Styles (the style space's order):

- `detour` (m): the path's largest sideways offset from the straight start-goal line, positive
  to the left of the direction of travel; the offset follows the task's bump profile along the
  path (centre bump, narrow bump or late bump);
- `timing` (1): the mean fraction of the start-goal distance covered over the movement's steps:
  0.5 at constant speed, above 0.5 a fast start, below a slow start (progress = τ^γ in normalised
  time τ, γ solved so the mean is the style);
- `weave` (m, `reach-2` only): amplitude of a 1.5-period side-to-side oscillation along the path.

Variants: `reach-3` (3 tasks, detour and timing, 45 steps of (x, y)) and `reach-2` (2 tasks,
detour, timing and weave, 80 steps of (x, y, heading); heading in rad is the direction of the
noise-free velocity). Ξ: every style of a regular grid (6 levels per dimension in reach-3, 4 in
reach-2) in every task, states with i.i.d. Gaussian position noise (`noise_m`) drawn from
`numpy.random.default_rng(data_seed)`. `measured` is the measure below applied to the states;
`commanded` the grid style.

The measure (`measure_reach`, torch, differentiable): progress = projection of (position - start)
on the start-goal direction over the distance; timing = its mean over the steps; detour (and
weave) by least squares of the sideways offset on the task's bump profile (and sin 3πp) at the
measured progress p. On noise-free trajectories it returns the generated style exactly.

Training set per task: the 2^S corner styles labelled in `itertools.product([-1, 1], repeat=S)`
order (-1 = low end) plus `default_n_random_per_task` random other styles unlabeled; with
label_mode "intermediate" 2^S random interior styles (the same in every task) take the labels.
Tolerance ("same style"): a sixth of the range per dimension (half a level step of a 4-level grid,
the polynomials' rule).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from study.benchmark.envs import BenchmarkData, Selection, StyleSpace

LABEL_MODES = ("extremes", "intermediate")
DT_S = 0.1  # seconds per step
STYLE_RANGES = {"detour": (-0.25, 0.25), "timing": (0.35, 0.65), "weave": (0.0, 0.12)}
STYLE_UNITS = {"detour": "m", "timing": "1", "weave": "m"}
_LATE_PEAK = float(np.max(np.linspace(0, 1, 100001) * np.sin(np.pi * np.linspace(0, 1, 100001))))


@dataclass(frozen=True)
class ReachTask:
    """One reach: start and goal (m) and the bump profile of the detour ("centre", "narrow", "late")."""

    name: str
    start: tuple[float, float]
    goal: tuple[float, float]
    bump: str

    def frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """(start, unit direction u, left normal n, distance L in m)."""
        s, g = np.asarray(self.start, float), np.asarray(self.goal, float)
        length = float(np.linalg.norm(g - s))
        u = (g - s) / length
        return s, u, np.array([-u[1], u[0]]), length


@dataclass(frozen=True)
class ReachVariant:
    tasks: tuple[ReachTask, ...]
    styles: tuple[str, ...]
    length: int  # steps
    levels: int  # grid levels per style dimension
    heading: bool  # states (x, y, heading) rather than (x, y)
    n_random: int  # default random unlabeled demos per task


VARIANTS: dict[str, ReachVariant] = {
    "reach-3": ReachVariant(
        tasks=(ReachTask("right", (0.0, 0.0), (1.0, 0.0), "centre"),
               ReachTask("up", (0.0, 0.0), (0.0, 1.0), "narrow"),
               ReachTask("back-left", (1.0, 1.0), (0.2, 0.4), "late")),
        styles=("detour", "timing"), length=45, levels=6, heading=False, n_random=2),
    "reach-2": ReachVariant(
        tasks=(ReachTask("long-right", (0.0, 0.0), (1.5, 0.0), "centre"),
               ReachTask("diagonal", (0.0, 0.5), (1.0, 1.5), "late")),
        styles=("detour", "timing", "weave"), length=80, levels=4, heading=True, n_random=4),
}


def bump(kind: str, p: Any) -> Any:
    """The detour's profile along progress p in [0, 1] (numpy or torch), peak 1."""
    import torch

    sin = torch.sin if isinstance(p, torch.Tensor) else np.sin
    if kind == "centre":
        return sin(np.pi * p)
    if kind == "narrow":
        return sin(np.pi * p) ** 2
    if kind == "late":
        return p * sin(np.pi * p) / _LATE_PEAK
    raise ValueError(f"unknown bump {kind!r}; expected centre, narrow or late")


def timing_exponent(timing: float, length: int) -> float:
    """γ with mean over the `length` steps of τ^γ equal to `timing` (τ = 0 .. 1 evenly)."""
    from scipy.optimize import brentq

    lo, hi = STYLE_RANGES["timing"]
    if not lo - 1e-9 <= timing <= hi + 1e-9:
        raise ValueError(f"timing must lie in [{lo}, {hi}]; got {timing}")
    tau = np.linspace(0.0, 1.0, length)
    return float(brentq(lambda g: float(np.mean(tau ** g)) - timing, 0.05, 20.0, xtol=1e-14))


def reach_trajectory(task: ReachTask, style: dict[str, float], length: int, heading: bool = False,
                     noise: np.ndarray | None = None) -> np.ndarray:
    """(length, 2 or 3) states of one demo: x, y in m (+ heading in rad); `noise` (length, 2) m is
    added to the positions (the heading is that of the noise-free path)."""
    start, u, n, dist = task.frame()
    p = np.linspace(0.0, 1.0, length) ** timing_exponent(style["timing"], length)
    side = style["detour"] * bump(task.bump, p) + style.get("weave", 0.0) * np.sin(3.0 * np.pi * p)
    pos = start + dist * p[:, None] * u + side[:, None] * n
    cols = [pos + (0.0 if noise is None else noise)]
    if heading:
        vel = np.gradient(pos, axis=0)
        cols.append(np.arctan2(vel[:, 1], vel[:, 0])[:, None])
    return np.concatenate(cols, axis=1)


def measure_reach(states: Any, task: ReachTask, styles: tuple[str, ...]) -> Any:
    """(B, T, D) states (torch or numpy; x, y first) of `task` -> (B, S) styles in `styles` order,
    in the styles' units (module docstring). Torch in, torch out (differentiable)."""
    import torch

    is_np = not isinstance(states, torch.Tensor)
    x = torch.as_tensor(np.asarray(states, dtype=np.float64)) if is_np else states
    start, u, n, dist = (torch.as_tensor(v, dtype=x.dtype) if isinstance(v, np.ndarray) else v
                         for v in task.frame())
    rel = x[..., :2] - start
    along = rel @ u / dist
    side = rel @ n
    p = along.clamp(0.0, 1.0)
    basis = [bump(task.bump, p)] + ([torch.sin(3.0 * np.pi * p)] if "weave" in styles else [])
    b = torch.stack(basis, dim=-1)  # (B, T, K)
    gram = b.transpose(1, 2) @ b + 1e-9 * torch.eye(b.shape[-1], dtype=x.dtype)
    coef = torch.linalg.solve(gram, (b.transpose(1, 2) @ side[..., None]))[..., 0]
    cols = {"detour": coef[:, 0], "timing": along.mean(dim=1)}
    if "weave" in styles:
        cols["weave"] = coef[:, 1]
    out = torch.stack([cols[s] for s in styles], dim=1)
    return out.numpy() if is_np else out


@lru_cache(maxsize=8)
def _build(name: str, data_seed: int, noise_m: float) -> tuple[np.ndarray, ...]:
    var = VARIANTS[name]
    levels = [np.linspace(*STYLE_RANGES[s], var.levels) for s in var.styles]
    grid = np.array(list(itertools.product(*levels)))
    rng = np.random.default_rng(data_seed)
    trajs, tasks = [], []
    for k, task in enumerate(var.tasks):
        for row in grid:
            noise = rng.normal(0.0, noise_m, size=(var.length, 2))
            trajs.append(reach_trajectory(task, dict(zip(var.styles, row)), var.length, var.heading, noise))
            tasks.append(k)
    x = np.stack(trajs)
    task_ids = np.asarray(tasks, dtype=np.int64)
    measured = np.concatenate([measure_reach(x[task_ids == k], t, var.styles) for k, t in enumerate(var.tasks)])
    return x, task_ids, measured, np.tile(grid, (len(var.tasks), 1))


@dataclass(frozen=True)
class ReachProvider:
    """A planar-reach variant, `reach-3` or `reach-2` (module docstring)."""

    name: str = "reach-3"
    data_seed: int = 0
    noise_m: float = 0.003  # position noise, m (standard deviation)
    path: str | None = None  # no data file: the set is computed; --data is refused

    def __post_init__(self) -> None:
        if self.name not in VARIANTS:
            raise ValueError(f"unknown reach variant {self.name!r}; valid: {', '.join(VARIANTS)}")
        if not (isinstance(self.data_seed, (int, np.integer)) and self.data_seed >= 0):
            raise ValueError(f"data_seed must be a non-negative integer; got {self.data_seed!r}")
        if not (np.isfinite(self.noise_m) and 0.0 <= self.noise_m <= 0.05):
            raise ValueError(f"noise_m must lie in [0, 0.05] m; got {self.noise_m!r}")

    @property
    def variant(self) -> ReachVariant:
        return VARIANTS[self.name]

    @property
    def style_space(self) -> StyleSpace:
        names = self.variant.styles
        low = tuple(STYLE_RANGES[s][0] for s in names)
        high = tuple(STYLE_RANGES[s][1] for s in names)
        return StyleSpace(names=names, units=tuple(STYLE_UNITS[s] for s in names), low=low, high=high,
                          tolerance=tuple((h - lo) / 6.0 for lo, h in zip(low, high)))

    @property
    def n_extremes_per_task(self) -> int:
        return 2 ** len(self.variant.styles)

    @property
    def default_n_random_per_task(self) -> int:
        return self.variant.n_random

    def load(self) -> BenchmarkData:
        if self.path is not None:
            raise ValueError(f"{self.name} has no data-set file (its trajectories are computed); drop --data")
        x, task_ids, measured, commanded = _build(self.name, int(self.data_seed), float(self.noise_m))
        dim = len(self.variant.styles)
        return BenchmarkData(
            env=self.name, trajectories=x.copy(), task_ids=task_ids.copy(), measured=measured.copy(),
            commanded=commanded.copy(), n_tasks=len(self.variant.tasks), style_dim=dim, raw=self.variant,
            label_corners=np.array(list(itertools.product([-1.0, 1.0], repeat=dim))),
        )

    def select(self, data: BenchmarkData, seed: int, n_random_per_task: int, label_mode: str) -> Selection:
        return select_grid(data, seed, n_random_per_task, label_mode)

    def measure(self, data: BenchmarkData, states: np.ndarray, task: int) -> np.ndarray:
        """Decoded states in true task `task` -> styles; NaN rows where the measure is not finite."""
        out = np.asarray(measure_reach(np.asarray(states, dtype=np.float64), self.variant.tasks[task],
                                       self.variant.styles))
        out[~np.all(np.isfinite(out), axis=1)] = np.nan
        return out

    def style_measure(self, data: BenchmarkData, sel: Selection) -> Any:
        """The measure in torch for `pecan-measured` (context: the demo's task; scale: the tolerance)."""
        from pecan.measured import StyleMeasure

        tasks, styles = self.variant.tasks, self.variant.styles
        return StyleMeasure(fn=lambda states, k: measure_reach(states, tasks[int(k)], styles),
                            context=[int(t) for t in data.task_ids[sel.indices]],
                            scale=list(self.style_space.tolerance))


def select_grid(data: BenchmarkData, seed: int, n_random_per_task: int, label_mode: str) -> Selection:
    """Per task the 2^S labelled styles, then `n_random_per_task` other styles unlabeled (-1),
    drawn by numpy default_rng(seed) without replacement and sorted. Ξ is task-major with the same
    style order in every task; "extremes" labels the grid corners, "intermediate" 2^S random
    interior styles (the same in every task), labelled in the order drawn."""
    if label_mode not in LABEL_MODES:
        raise ValueError(f"unknown label_mode {label_mode!r}; expected one of {list(LABEL_MODES)}")
    if isinstance(n_random_per_task, bool) or not isinstance(n_random_per_task, (int, np.integer)) \
            or n_random_per_task < 0:
        raise ValueError(f"n_random_per_task must be a non-negative integer; got {n_random_per_task!r}")
    styles = data.commanded[data.task_ids == 0]
    n_styles, dim = styles.shape
    low, high = styles.min(axis=0), styles.max(axis=0)
    signs = np.asarray(data.label_corners)
    corners = np.array([int(np.flatnonzero(np.all(styles == np.where(s > 0, high, low), axis=1))[0])
                        for s in signs])
    rng = np.random.default_rng(seed)
    inner = np.setdiff1d(np.arange(n_styles), corners)
    if label_mode == "extremes":
        labelled = corners
    else:
        interior = np.flatnonzero(np.all((styles > low) & (styles < high), axis=1))
        if interior.size < len(signs):
            raise ValueError(f"only {interior.size} interior styles; Ours-X needs {len(signs)}")
        labelled = rng.choice(interior, size=len(signs), replace=False)
    rest = np.setdiff1d(inner, labelled)
    if n_random_per_task > rest.size:
        raise ValueError(f"n_random_per_task={n_random_per_task} exceeds the {rest.size} unlabeled styles per task")
    indices: list[int] = []
    labels: list[int] = []
    for task in range(data.n_tasks):
        base = task * n_styles
        extra = np.sort(rng.choice(rest, size=int(n_random_per_task), replace=False))
        indices += (base + labelled).tolist() + (base + extra).tolist()
        labels += list(range(len(signs))) + [-1] * extra.size
    return Selection(np.asarray(indices, dtype=np.int64), np.asarray(labels, dtype=np.int64))
