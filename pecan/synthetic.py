"""A small synthetic multi-task data set with a known style, for tests, examples and baselines.

Two tasks, planar trajectories (T, 2). Style theta in [0, 1]^d (d = 1 or 2):
  theta_1 = speed (the point travels 1 + 2*theta_1 units in total, easing in),
  theta_2 = lateral deviation (a bump of amplitude 0.2 + 0.8*theta_2 across the travel direction).
Task 0 travels along +x from (0, 0); task 1 travels along +y from (4, -1) and bumps to -x, so the
same style looks different in each task, as in the driving data set (SPEC §4).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ToyDataset:
    """states (N, T, 2); styles (N, d) in [0, 1]; task_ids (N,) in {0, 1}."""

    states: np.ndarray
    styles: np.ndarray
    task_ids: np.ndarray


def toy_trajectory(task: int, style: np.ndarray, length: int = 40) -> np.ndarray:
    """One (length, 2) trajectory of `task` (0 or 1) with style (d,) in [0, 1]^d."""
    s = np.linspace(0.0, 1.0, length)
    speed = float(style[0])
    bump = float(style[1]) if len(style) > 1 else 0.5
    along = (1.0 + 2.0 * speed) * (s - np.sin(np.pi * s) / np.pi * 0.5)
    across = (0.2 + 0.8 * bump) * np.sin(np.pi * s)
    if task == 0:
        return np.stack([along, across], axis=1)
    if task == 1:
        return np.stack([4.0 - across, -1.0 + along], axis=1)
    raise ValueError(f"toy task must be 0 or 1; got {task}")


def make_toy_dataset(
    n_per_axis: int = 5, style_dim: int = 2, length: int = 40, noise: float = 0.0, seed: int = 0
) -> ToyDataset:
    """Every task with every style of an n_per_axis^d grid over [0, 1]^d (task-major order).

    `seed` drives only the optional Gaussian state noise of std `noise`.
    """
    if style_dim not in (1, 2):
        raise ValueError(f"the toy data set has style_dim 1 or 2; got {style_dim}")
    if n_per_axis < 2:
        raise ValueError(f"n_per_axis must be >= 2 (the extremes); got {n_per_axis}")
    grid = np.array(list(itertools.product(np.linspace(0, 1, n_per_axis), repeat=style_dim)))
    rng = np.random.default_rng(seed)
    states, styles, tasks = [], [], []
    for task in (0, 1):
        for style in grid:
            traj = toy_trajectory(task, style, length)
            states.append(traj + noise * rng.standard_normal(traj.shape))
            styles.append(style)
            tasks.append(task)
    return ToyDataset(np.array(states), np.array(styles), np.array(tasks))


def toy_label_corners(style_dim: int) -> np.ndarray:
    """(2^d, d) ±1: the corner of the canonical cube each "extremes" label class of
    `select_toy_training_set` stands for (class c = the c-th corner in product order; style 0 = -1)."""
    return np.array(list(itertools.product([-1.0, 1.0], repeat=style_dim)))


def select_toy_training_set(
    ds: ToyDataset, seed: int, n_random_per_task: int = 4, label_mode: str = "extremes"
) -> tuple[np.ndarray, np.ndarray]:
    """(indices, labels) of a training set: each task's 2^d corner styles plus random others.

    label_mode "extremes": corners labeled by their index in itertools.product([0, 1], repeat=d),
    the random picks unlabeled (-1). "intermediate": the random picks are labeled instead, by the
    nearest corner (the Ours-X ablation), the corners unlabeled. "none": all -1.
    `seed` drives which non-corner demos are picked.
    """
    if label_mode not in ("extremes", "intermediate", "none"):
        raise ValueError(f"label_mode must be 'extremes', 'intermediate' or 'none'; got {label_mode!r}")
    d = ds.styles.shape[1]
    corners = np.array(list(itertools.product([0.0, 1.0], repeat=d)))
    rng = np.random.default_rng(seed)
    idx, lab = [], []
    for task in np.unique(ds.task_ids):
        in_task = np.flatnonzero(ds.task_ids == task)
        corner_rows = []
        for c, corner in enumerate(corners):
            hit = in_task[np.all(np.isclose(ds.styles[in_task], corner), axis=1)]
            if len(hit) == 0:
                raise ValueError(f"task {task} has no trajectory with corner style {corner}")
            corner_rows.append((int(hit[0]), c))
        others = np.setdiff1d(in_task, [r for r, _ in corner_rows])
        picks = rng.choice(others, size=min(n_random_per_task, len(others)), replace=False)
        nearest = [int(np.argmin(np.linalg.norm(corners - ds.styles[p], axis=1))) for p in picks]
        for row, c in corner_rows:
            idx.append(row)
            lab.append(c if label_mode == "extremes" else -1)
        for row, c in zip(picks, nearest):
            idx.append(int(row))
            lab.append(c if label_mode == "intermediate" else -1)
    return np.array(idx), np.array(lab)
