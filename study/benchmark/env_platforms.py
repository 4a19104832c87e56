"""Benchmark provider for the robot platforms of paper §5 (`platforms`): 3 robots x 20 styles."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from study.benchmark.envs import BenchmarkData, Selection, StyleSpace
from study.envs.platforms import STYLE_HIGH, STYLE_LOW, STYLE_NAMES, STYLE_TOL, STYLE_UNITS

LABEL_MODES = ("extremes", "intermediate")


@dataclass(frozen=True)
class PlatformsProvider:
    """The 60-demo robosuite set of `study.datasets.platforms` (cached file, built on first use:
    ~10 min). Training set: per robot the 8 corners (labelled in itertools.product([-1, 1],
    repeat=3) order over (yaw, x, z)) + 1 random interior style = 27 demos (paper §5).
    Tolerance: 5 deg, 1.5 cm, 1.5 cm (the demos are verified against it)."""

    path: str | None = None
    seed: int = 0
    name: str = "platforms"
    style_space: StyleSpace = StyleSpace(names=STYLE_NAMES, units=STYLE_UNITS, low=STYLE_LOW,
                                         high=STYLE_HIGH, tolerance=STYLE_TOL)
    n_extremes_per_task: int = 8
    default_n_random_per_task: int = 1

    def load(self) -> BenchmarkData:
        from study.datasets.platforms import corner_signs, load_or_build_platforms_dataset

        ds = load_or_build_platforms_dataset(Path(self.path) if self.path else None, seed=self.seed)
        return BenchmarkData(
            env=self.name, trajectories=ds.trajectories, task_ids=ds.tasks, measured=ds.measured,
            commanded=ds.styles, n_tasks=len(ds.task_names), style_dim=3, raw=ds,
            label_corners=corner_signs(),
        )

    def select(self, data: BenchmarkData, seed: int, n_random_per_task: int, label_mode: str) -> Selection:
        return select_platforms(data, seed, n_random_per_task, label_mode)

    def measure(self, data: BenchmarkData, states: np.ndarray, task: int) -> np.ndarray:
        from pecan.decoded import per_point_measure
        from study.envs.platforms import ROBOTS, measure_style

        return per_point_measure(lambda traj, k: measure_style(traj, ROBOTS[k]), 3)(states, task)


def select_platforms(data: BenchmarkData, seed: int, n_random_per_task: int, label_mode: str) -> Selection:
    """Per robot: the 8 labelled styles, then `n_random_per_task` other styles unlabeled (-1),
    drawn without replacement by numpy default_rng(seed) and sorted. "extremes": the corners
    (style ids 0..7, labels 0..7); "intermediate" (Ours-X): 8 of the interior styles, the same in
    every robot, labelled in the order drawn. Styles are shared by the robots (ids per robot)."""
    from study.datasets.platforms import N_CORNERS

    if label_mode not in LABEL_MODES:
        raise ValueError(f"unknown label_mode {label_mode!r}; expected one of {list(LABEL_MODES)}")
    if isinstance(n_random_per_task, bool) or not isinstance(n_random_per_task, (int, np.integer)) \
            or n_random_per_task < 0:
        raise ValueError(f"n_random_per_task must be a non-negative integer; got {n_random_per_task!r}")
    n_styles = int(np.sum(data.task_ids == 0))
    rng = np.random.default_rng(seed)
    corners = np.arange(N_CORNERS)
    inner = np.arange(N_CORNERS, n_styles)
    if label_mode == "extremes":
        labelled = corners
    else:
        if inner.size < N_CORNERS:
            raise ValueError(f"only {inner.size} interior styles; Ours-X needs {N_CORNERS}")
        labelled = rng.choice(inner, size=N_CORNERS, replace=False)
    rest = np.setdiff1d(inner if label_mode == "extremes" else np.arange(n_styles), labelled)
    if n_random_per_task > rest.size:
        raise ValueError(f"n_random_per_task={n_random_per_task} exceeds the {rest.size} unlabeled styles per robot")
    indices, labels = [], []
    for task in range(data.n_tasks):
        base = task * n_styles
        extra = np.sort(rng.choice(rest, size=int(n_random_per_task), replace=False))
        indices += (base + labelled).tolist() + (base + extra).tolist()
        labels += list(range(N_CORNERS)) + [-1] * extra.size
    return Selection(np.asarray(indices, dtype=np.int64), np.asarray(labels, dtype=np.int64))
