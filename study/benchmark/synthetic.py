"""A tiny synthetic two-task, two-style environment for tests and smoke runs of the benchmark.

Styles lie on an `n_a` x `n_b` grid over [0, 1]²; every style is rendered in both tasks as a
(T, 4) trajectory of smooth, task-specific curves, so the true task and style are known exactly
(measured = commanded). Selection mirrors the driving one: per task the 4 grid corners labelled
0..3 ((0,0), (0,1), (1,0), (1,1)) plus `n_random_per_task` random unlabeled non-corner styles; with
label_mode="intermediate" 4 random non-corner styles get the labels instead. The seed of `select`
controls only those random picks; the data set itself has no randomness.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from study.benchmark.envs import BenchmarkData, Selection, StyleSpace


def measure_synthetic(states: np.ndarray, task: int) -> np.ndarray:
    """(N, T, 4) states of `task` -> (N, 2) styles (a, b), read back from the curves by least
    squares on their known shapes (exact on generated trajectories)."""
    x = np.asarray(states, dtype=np.float64)
    t = np.linspace(0.0, 1.0, x.shape[1])

    def slope(y: np.ndarray, basis: np.ndarray) -> np.ndarray:
        return y @ basis / float(basis @ basis)

    if task == 0:
        a = (slope(x[:, :, 0], t) - 1.0) / 2.0
        b = slope(x[:, :, 1], 0.6 * np.sin(np.pi * t))
    else:
        b = (slope(x[:, :, 0], t) - 0.5) / 1.5
        a = -slope(x[:, :, 1], t**2) - 0.5
    return np.stack([a, b], axis=1)


def synthetic_trajectory(task: int, a: float, b: float, length: int) -> np.ndarray:
    """(length, 4) states of style (a, b) in task 0 or 1."""
    t = np.linspace(0.0, 1.0, length)
    if task == 0:
        cols = [(1 + 2 * a) * t, 0.6 * b * np.sin(np.pi * t), 2 + t, np.zeros_like(t)]
    else:
        cols = [(0.5 + 1.5 * b) * t, -(0.5 + a) * t**2, np.ones_like(t), 2 - 2 * t]
    return np.stack(cols, axis=1)


@dataclass(frozen=True)
class SyntheticProvider:
    """Grid of n_a x n_b styles in two tasks; `length` time steps per trajectory."""

    n_a: int = 6
    n_b: int = 5
    length: int = 20
    name: str = "synthetic"
    style_space: StyleSpace = StyleSpace(
        names=("a", "b"), units=("1", "1"), low=(0.0, 0.0), high=(1.0, 1.0), tolerance=(0.1, 0.1)
    )

    def measure(self, data: BenchmarkData, states: np.ndarray, task: int) -> np.ndarray:
        return measure_synthetic(states, task)

    def load(self) -> BenchmarkData:
        styles = np.array([(a, b) for a in np.linspace(0, 1, self.n_a) for b in np.linspace(0, 1, self.n_b)])
        trajs, tasks, st = [], [], []
        for task in (0, 1):
            for a, b in styles:
                trajs.append(synthetic_trajectory(task, a, b, self.length))
                tasks.append(task)
                st.append((a, b))
        st_arr = np.asarray(st)
        corners = np.array([[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]])  # labels 0..3 below
        return BenchmarkData(self.name, np.stack(trajs), np.asarray(tasks), st_arr, st_arr.copy(), 2, 2,
                             label_corners=corners)

    def select(self, data: BenchmarkData, seed: int, n_random_per_task: int, label_mode: str) -> Selection:
        if label_mode not in ("extremes", "intermediate"):
            raise ValueError(f"label_mode must be 'extremes' or 'intermediate'; got {label_mode!r}")
        rng = np.random.default_rng(seed)
        style = data.commanded
        corner_of = {(0.0, 0.0): 0, (0.0, 1.0): 1, (1.0, 0.0): 2, (1.0, 1.0): 3}
        keys = [tuple(s) for s in style[data.task_ids == 0]]
        inner = [i for i, k in enumerate(keys) if k not in corner_of]
        n_styles = len(keys)
        if label_mode == "extremes":
            labelled = {keys.index(c): lab for c, lab in corner_of.items()}
        else:
            labelled = {int(i): lab for lab, i in enumerate(rng.choice(inner, 4, replace=False))}
        indices, labels = [], []
        for task in range(data.n_tasks):
            free = [i for i in inner if i not in labelled]
            picks = rng.choice(free, n_random_per_task, replace=False)
            for i, lab in labelled.items():
                indices.append(task * n_styles + i)
                labels.append(lab)
            indices.extend(task * n_styles + int(i) for i in picks)
            labels.extend([-1] * n_random_per_task)
        return Selection(np.asarray(indices), np.asarray(labels))
