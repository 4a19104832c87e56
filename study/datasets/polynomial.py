"""Polynomial styles (paper appendix D): y = (a0 + a1 x + ... + an x^n) * b, d = n + 1 coefficients.

Two tasks, b = +1 (task 0) and b = -1 (task 1). The style is the coefficient vector
(a0, ..., an); each coefficient takes 3 levels (low, middle, high of ``coef_range``), so there are
3^d styles, rendered in both tasks: Ξ has 2 * 3^d trajectories of ``length`` states (x, y) with
x evenly spaced over ``x_range``. Order: task-major, then the styles in
``itertools.product(range(3), repeat=d)`` order (the last coefficient varies fastest).

The coefficient range is positive by default ([0.5, 1.5]): with a range symmetric about 0 the
trajectory of style a in task b = +1 would equal that of style -a in task b = -1, and the task
could not be told from the trajectory.

`measure_coefficients` recovers the style from the states by least squares of b * y on the
monomials of x (exact on generated trajectories). There is no randomness in the data set; the
training-set seed of `select_polynomial_training_set` controls only which demos are picked.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

TASK_SIGNS = (1.0, -1.0)
LEVELS = 3
LABEL_MODES = ("extremes", "intermediate")


@dataclass(frozen=True)
class PolynomialDataset:
    """``states`` (N, T, 2) (x, y); ``task_ids`` (N,); ``coefficients`` (N, d) commanded;
    ``measured`` (N, d) by least squares; ``degree`` n; ``coef_range`` and ``x_range``."""

    states: np.ndarray
    task_ids: np.ndarray
    coefficients: np.ndarray
    measured: np.ndarray
    degree: int
    coef_range: tuple[float, float]
    x_range: tuple[float, float]

    @property
    def dim(self) -> int:
        return self.degree + 1

    @property
    def n_styles(self) -> int:
        return LEVELS ** self.dim


def _check(degree: int, coef_range, x_range, length: int) -> None:
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or not 0 <= degree <= 8:
        raise ValueError(f"degree must be an integer in 0..8; got {degree!r}")
    if not coef_range[0] < coef_range[1] or not x_range[0] < x_range[1]:
        raise ValueError(f"ranges must be (low, high) with low < high; got {coef_range}, {x_range}")
    if length < degree + 2:
        raise ValueError(f"length must exceed degree + 1 = {degree + 1} points; got {length}")


def style_levels(degree: int, coef_range=(0.5, 1.5)) -> np.ndarray:
    """(3^d, d) coefficient vectors, itertools.product order over (low, mid, high)."""
    lo, hi = coef_range
    values = np.array([lo, (lo + hi) / 2.0, hi])
    return np.array([values[list(k)] for k in itertools.product(range(LEVELS), repeat=degree + 1)])


def polynomial_trajectory(coefficients, task: int, length: int = 30, x_range=(-1.0, 1.0)) -> np.ndarray:
    """(length, 2) states (x, y) of y = b * sum_i a_i x^i, b = TASK_SIGNS[task]."""
    a = np.asarray(coefficients, dtype=np.float64)
    x = np.linspace(x_range[0], x_range[1], length)
    y = TASK_SIGNS[task] * (np.vander(x, len(a), increasing=True) @ a)
    return np.stack([x, y], axis=1)


def measure_coefficients(states: np.ndarray, task: int, degree: int) -> np.ndarray:
    """(T, 2) states in task `task` -> the d = degree + 1 coefficients (least squares of b * y on
    1, x, ..., x^n). ValueError when the x values cannot determine them (too few distinct x)."""
    s = np.asarray(states, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != 2:
        raise ValueError(f"states must have shape (T, 2); got {s.shape}")
    if task not in (0, 1):
        raise ValueError(f"task must be 0 (b = +1) or 1 (b = -1); got {task!r}")
    x, y = s[:, 0], s[:, 1]
    vander = np.vander(x, degree + 1, increasing=True)
    if not np.all(np.isfinite(s)):
        raise ValueError("the x values cannot determine the coefficients")
    # rank from the solve's own SVD (the cutoff of `matrix_rank`: eps * max(T, d) * largest)
    coef, _, rank, _ = np.linalg.lstsq(vander, TASK_SIGNS[task] * y, rcond=None)
    if rank < degree + 1:
        raise ValueError("the x values cannot determine the coefficients")
    return coef


def build_polynomial_dataset(degree: int, coef_range=(0.5, 1.5), x_range=(-1.0, 1.0),
                             length: int = 30) -> PolynomialDataset:
    """All 3^d styles in both tasks (deterministic)."""
    _check(degree, coef_range, x_range, length)
    styles = style_levels(degree, coef_range)
    states, tasks, coefs, measured = [], [], [], []
    for task in range(len(TASK_SIGNS)):
        for a in styles:
            traj = polynomial_trajectory(a, task, length, x_range)
            states.append(traj)
            tasks.append(task)
            coefs.append(a)
            measured.append(measure_coefficients(traj, task, degree))
    return PolynomialDataset(np.stack(states), np.asarray(tasks, dtype=np.int64), np.asarray(coefs),
                             np.asarray(measured), int(degree), tuple(coef_range), tuple(x_range))


def corner_style_ids(degree: int) -> np.ndarray:
    """Style ids of the 2^d corners, in itertools.product([-1, 1], repeat=d) order."""
    d = degree + 1
    return np.array([int(sum((0 if s < 0 else 2) * LEVELS ** (d - 1 - i) for i, s in enumerate(c)))
                     for c in itertools.product([-1, 1], repeat=d)])


def default_random_per_task(degree: int) -> int:
    """Unlabeled demos per task so the training set is half of Ξ: (3^d + 1) / 2 - 2^d per task."""
    d = degree + 1
    return (LEVELS ** d + 1) // 2 - 2 ** d


def select_polynomial_training_set(ds: PolynomialDataset, seed: int, n_random_per_task: int | None = None,
                                   label_mode: str = "extremes") -> tuple[np.ndarray, np.ndarray]:
    """(indices, labels): per task the 2^d labelled classes, then `n_random_per_task` unlabeled
    (-1) other styles drawn without replacement by numpy default_rng(seed), sorted.

    "extremes": the corners, labelled 0..2^d-1 in itertools.product([-1, 1], repeat=d) order.
    "intermediate" (Ours-X): 2^d distinct non-corner styles drawn by the seed, the same in every
    task, labelled in the order drawn.
    """
    if label_mode not in LABEL_MODES:
        raise ValueError(f"unknown label_mode {label_mode!r}; expected one of {list(LABEL_MODES)}")
    k = default_random_per_task(ds.degree) if n_random_per_task is None else n_random_per_task
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
        raise ValueError(f"n_random_per_task must be a non-negative integer; got {k!r}")
    rng = np.random.default_rng(seed)
    corners = corner_style_ids(ds.degree)
    if label_mode == "extremes":
        labelled = corners
    else:
        others = np.setdiff1d(np.arange(ds.n_styles), corners)
        labelled = rng.choice(others, size=len(corners), replace=False)
    rest = np.setdiff1d(np.arange(ds.n_styles), labelled)
    if k > rest.size:
        raise ValueError(f"n_random_per_task={k} exceeds the {rest.size} unlabeled styles per task")
    indices, labels = [], []
    for task in range(len(TASK_SIGNS)):
        extra = np.sort(rng.choice(rest, size=int(k), replace=False))
        indices += (task * ds.n_styles + labelled).tolist() + (task * ds.n_styles + extra).tolist()
        labels += list(range(len(labelled))) + [-1] * len(extra)
    return np.asarray(indices, dtype=np.int64), np.asarray(labels, dtype=np.int64)
