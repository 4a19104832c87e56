"""Benchmark provider for the polynomial styles of appendix D (`polynomial-4/5/6`)."""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from study.benchmark.envs import BenchmarkData, Selection, StyleSpace


@lru_cache(maxsize=8)
def _dataset(degree: int, coef_range: tuple[float, float], x_range: tuple[float, float], length: int):
    from study.datasets.polynomial import build_polynomial_dataset

    return build_polynomial_dataset(degree, coef_range, x_range, length)


@dataclass(frozen=True)
class PolynomialProvider:
    """y = b * (a0 + ... + an x^n), d = n + 1 = `dim` coefficients, 3 levels each in `coef_range`,
    `length` points over `x_range`: Ξ = 2 * 3^d trajectories (`study.datasets.polynomial`).

    Training set: per task the 2^d corners (labelled) + `default_n_random_per_task` random others,
    i.e. half of Ξ. The style tolerance is half a level step (a quarter of the range): two
    coefficient vectors are "the same style" when every coefficient is on the same level.
    """

    dim: int = 4
    coef_low: float = 0.5
    coef_high: float = 1.5
    x_low: float = -1.0
    x_high: float = 1.0
    length: int = 30
    path: str | None = None  # no data file: the set is computed; --data is refused
    name: str = "polynomial-4"

    @property
    def style_space(self) -> StyleSpace:
        step = (self.coef_high - self.coef_low) / 2.0
        return StyleSpace(
            names=tuple(f"a{i}" for i in range(self.dim)), units=("1",) * self.dim,
            low=(self.coef_low,) * self.dim, high=(self.coef_high,) * self.dim,
            tolerance=(step / 2.0,) * self.dim,
        )

    @property
    def n_extremes_per_task(self) -> int:
        return 2 ** self.dim

    @property
    def default_n_random_per_task(self) -> int:
        from study.datasets.polynomial import default_random_per_task

        return default_random_per_task(self.dim - 1)

    def _ds(self):
        if self.path is not None:
            raise ValueError(f"{self.name} has no data-set file (its trajectories are computed); drop --data")
        return _dataset(self.dim - 1, (self.coef_low, self.coef_high), (self.x_low, self.x_high), self.length)

    def load(self) -> BenchmarkData:
        ds = self._ds()
        return BenchmarkData(
            env=self.name, trajectories=ds.states, task_ids=ds.task_ids, measured=ds.measured,
            commanded=ds.coefficients, n_tasks=2, style_dim=self.dim, raw=ds,
            label_corners=np.array(list(itertools.product([-1.0, 1.0], repeat=self.dim))),
        )

    def select(self, data: BenchmarkData, seed: int, n_random_per_task: int, label_mode: str) -> Selection:
        from study.datasets.polynomial import select_polynomial_training_set

        idx, labels = select_polynomial_training_set(data.raw, seed, n_random_per_task, label_mode)
        return Selection(idx, labels)

    def measure(self, data: BenchmarkData, states: np.ndarray, task: int) -> np.ndarray:
        from pecan.decoded import per_point_measure
        from study.datasets.polynomial import measure_coefficients

        degree = self.dim - 1
        return per_point_measure(lambda traj, k: measure_coefficients(traj, k, degree), self.dim)(states, task)
