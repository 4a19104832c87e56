"""A participant's picture of "where in the canonical space gives which style", and its inverse.

The picture is a Gaussian-process regression of the observed styles on z: a prior mean (the
clicker: bilinear interpolation of the four corners it was shown; the slider user: the middle of the
range) plus an RBF correction (optionally with a linear term) fitted to every (z, perceived style)
pair observed so far, each with its own noise. Choosing where to click = the grid point whose
predicted style is closest to the target, distances divided by the tolerance.
Styles are in normalised units (see `study.simulated.params`).
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

PriorMean = Callable[[np.ndarray], np.ndarray]  # (m, d_z) -> (m, n_out)


class ResponseModel:
    """GP regression of (m, n_out) normalised styles on z in [-1, 1]^d_z."""

    def __init__(self, prior: PriorMean, lengthscale: float, signal_sd: float = 0.3, linear_sd: float = 0.0) -> None:
        self.prior = prior
        self.lengthscale = float(lengthscale)
        self.signal_sd = float(signal_sd)
        self.linear_sd = float(linear_sd)
        self._z: list[np.ndarray] = []
        self._y: list[np.ndarray] = []
        self._noise: list[float] = []
        self._fit: Optional[tuple[np.ndarray, np.ndarray]] = None

    @property
    def n_observations(self) -> int:
        return len(self._z)

    def observe(self, z: np.ndarray, style: np.ndarray, noise_sd: float) -> None:
        """Add one observation: the participant saw normalised `style` (n_out,) at `z` (d_z,)."""
        self._z.append(np.asarray(z, dtype=np.float64).reshape(-1))
        self._y.append(np.asarray(style, dtype=np.float64).reshape(-1))
        self._noise.append(max(float(noise_sd), 1e-3))
        self._fit = None

    def forget(self, keep: int) -> None:
        """Drop every observation after the first `keep` (e.g. keep only the corners)."""
        del self._z[keep:], self._y[keep:], self._noise[keep:]
        self._fit = None

    def _kernel(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d2 = np.sum((a[:, None, :] - b[None, :, :]) ** 2, axis=-1)
        k = self.signal_sd**2 * np.exp(-0.5 * d2 / self.lengthscale**2)
        if self.linear_sd > 0:
            k = k + self.linear_sd**2 * (1.0 + a @ b.T)
        return k

    def predict(self, z: np.ndarray) -> np.ndarray:
        """Posterior mean (m, n_out) of the normalised style at each row of `z` (m, d_z)."""
        z = np.atleast_2d(np.asarray(z, dtype=np.float64))
        mean = self.prior(z)
        if not self._z:
            return mean
        if self._fit is None:
            zs = np.stack(self._z)
            k = self._kernel(zs, zs) + np.diag(np.square(self._noise))
            resid = np.stack(self._y) - self.prior(zs)
            self._fit = (zs, np.linalg.solve(k, resid))
        zs, alpha = self._fit
        return mean + self._kernel(z, zs) @ alpha

    def best(self, grid: np.ndarray, target: np.ndarray, tolerance: np.ndarray) -> np.ndarray:
        """The row of `grid` whose predicted style is closest to `target` (each output's distance
        divided by its `tolerance`, all normalised, broadcast to n_out)."""
        pred = self.predict(grid)
        cost = np.sum(((pred - target) / tolerance) ** 2, axis=1)
        return grid[int(np.argmin(cost))]


def square_grid(n: int = 41) -> np.ndarray:
    """An n × n grid of candidate clicks over [-1, 1]² (rows (z1, z2))."""
    u = np.linspace(-1.0, 1.0, n)
    return np.array([(a, b) for a in u for b in u])


def slider_grid(n: int = 201) -> np.ndarray:
    """Candidate slider positions over [-1, 1], as an (n, 1) array."""
    return np.linspace(-1.0, 1.0, n)[:, None]


def bilinear(corners: dict[tuple[float, float], np.ndarray]) -> PriorMean:
    """Bilinear interpolation over [-1, 1]² through the styles seen at the four corners."""
    c = {k: np.asarray(v, dtype=np.float64) for k, v in corners.items()}

    def mean(z: np.ndarray) -> np.ndarray:
        u, v = (z[:, :1] + 1.0) / 2.0, (z[:, 1:2] + 1.0) / 2.0
        return ((1 - u) * (1 - v) * c[(-1.0, -1.0)] + (1 - u) * v * c[(-1.0, 1.0)]
                + u * (1 - v) * c[(1.0, -1.0)] + u * v * c[(1.0, 1.0)])

    return mean
