"""REML and Satterthwaite degrees of freedom for a linear mixed model with one random intercept.

With 10-20 participants a Wald z for a mixed model's fixed effect is anti-conservative. lmerTest
(Kuznetsova, Brockhoff & Christensen 2017) replaces it by a t statistic whose degrees of freedom
come from Satterthwaite's approximation:

    df = 2 V(θ̂)² / (∇V' A ∇V),

where V(θ) = L' Cov(β̂; θ) L is the variance of the contrast L'β̂ as a function of the variance
parameters θ, ∇V its gradient at the REML estimate and A the asymptotic covariance of the variance
parameters (2 × the inverse Hessian of the REML criterion, over its positive eigenvalues).

This module follows lmerTest's parameterisation of the variance parameters, (θ, σ) with
θ = σ_participant / σ (lme4's relative Cholesky factor) and σ the residual SD, so that a fit on the
boundary (θ = 0) gets the same df as lmerTest. Derivatives are central differences with Richardson
extrapolation (as numDeriv's, which lmerTest uses). The model is small (one observation per
participant and period), so the n × n matrices are dense.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

SINGULAR_TOL = 1e-4  # lme4's isSingular(): θ below this (on a variance with lower bound 0)


@dataclass(frozen=True)
class RandomInterceptFit:
    """REML fit of y = Xβ + b_group + e: estimates, covariance, variance parameters, Satterthwaite df."""

    beta: np.ndarray  # fixed effects, the columns of X
    cov_beta: np.ndarray  # Cov(β̂) = σ² (X' Λ⁻¹ X)⁻¹
    theta: float  # σ_participant / σ
    sigma: float  # residual SD
    df: np.ndarray  # Satterthwaite df of each coefficient
    reml_criterion: float  # -2 REML log-likelihood (lme4's "REML criterion at convergence")

    @property
    def singular(self) -> bool:
        """True where lme4's `isSingular()` is TRUE: θ < 1e-4."""
        return self.theta < SINGULAR_TOL

    @property
    def se(self) -> np.ndarray:
        """Standard errors of the fixed effects."""
        return np.sqrt(np.diag(self.cov_beta))


class _Reml:
    """The REML criterion of the model as a function of (θ, σ), and Cov(β̂) as a function of them."""

    def __init__(self, y: np.ndarray, x: np.ndarray, groups: np.ndarray) -> None:
        self.y, self.x = np.asarray(y, float), np.asarray(x, float)
        g = np.asarray(groups)
        self.zz = (g[:, None] == g[None, :]).astype(float)
        self.n, self.p = self.x.shape

    def _parts(self, theta: float) -> tuple[np.ndarray, np.ndarray, float, float, float]:
        lam = np.eye(self.n) + theta * theta * self.zz
        chol = np.linalg.cholesky(lam)
        lx = np.linalg.solve(chol, self.x)
        ly = np.linalg.solve(chol, self.y)
        m = lx.T @ lx  # X' Λ⁻¹ X
        beta = np.linalg.solve(m, lx.T @ ly)
        resid = ly - lx @ beta
        logdet_lam = 2.0 * float(np.sum(np.log(np.diag(chol))))
        logdet_m = float(np.linalg.slogdet(m)[1])
        return m, beta, float(resid @ resid), logdet_lam, logdet_m

    def deviance(self, theta: float, sigma: float) -> float:
        """-2 REML log-likelihood at (θ, σ) (β at its GLS estimate given θ)."""
        _, _, rss, logdet_lam, logdet_m = self._parts(theta)
        s2 = sigma * sigma
        return (logdet_lam + logdet_m + rss / s2
                + (self.n - self.p) * math.log(2.0 * math.pi * s2))

    def profiled(self, theta: float) -> float:
        """The REML criterion with σ at its estimate given θ (σ² = weighted RSS / (n − p))."""
        return self.deviance(theta, self.sigma_hat(theta))

    def sigma_hat(self, theta: float) -> float:
        """The REML estimate of σ given θ."""
        return math.sqrt(self._parts(theta)[2] / (self.n - self.p))

    def beta_cov(self, theta: float, sigma: float) -> tuple[np.ndarray, np.ndarray]:
        """(β̂, Cov(β̂)) at (θ, σ)."""
        m, beta, _, _, _ = self._parts(theta)
        return beta, sigma * sigma * np.linalg.inv(m)


def _step(x: float, d: float) -> float:
    # numDeriv's first step: d relative (1e-4 in jacobian(), 0.1 in hessian()), 1e-4 near zero
    return abs(d * x) + (1e-4 if abs(x) < math.sqrt(np.finfo(float).eps / 7e-7) else 0.0)


def _richardson(estimate: Callable[[float], np.ndarray], levels: int = 4) -> np.ndarray:
    """Richardson extrapolation of a central-difference estimate with error O(h²), halving h."""
    table = [np.asarray(estimate(0.5**k), float) for k in range(levels)]
    for m in range(1, levels):
        factor = 4.0**m
        table = [(factor * table[k + 1] - table[k]) / (factor - 1.0) for k in range(len(table) - 1)]
    return table[0]


def _jacobian(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray) -> np.ndarray:
    """d f / d x (columns = components of x) by Richardson-extrapolated central differences."""
    cols = []
    for i in range(x.size):
        h0 = _step(float(x[i]), 1e-4)
        e = np.zeros_like(x)
        e[i] = 1.0

        def central(scale: float, e: np.ndarray = e, h0: float = h0) -> np.ndarray:
            h = h0 * scale
            return (np.ravel(f(x + h * e)) - np.ravel(f(x - h * e))) / (2.0 * h)

        cols.append(_richardson(central))
    return np.column_stack(cols)


def _hessian(f: Callable[[np.ndarray], float], x: np.ndarray) -> np.ndarray:
    """Second derivatives of a scalar f at x by Richardson-extrapolated central differences."""
    k = x.size
    h0 = np.array([_step(float(v), 0.1) for v in x])
    f0 = f(x)
    out = np.zeros((k, k))
    for i in range(k):
        for j in range(i, k):
            ei, ej = np.eye(k)[i], np.eye(k)[j]

            def second(scale: float, i: int = i, j: int = j, ei: np.ndarray = ei,
                       ej: np.ndarray = ej) -> np.ndarray:
                hi, hj = h0[i] * scale, h0[j] * scale
                if i == j:
                    return np.array((f(x + hi * ei) - 2.0 * f0 + f(x - hi * ei)) / (hi * hi))
                return np.array((f(x + hi * ei + hj * ej) - f(x + hi * ei - hj * ej)
                                 - f(x - hi * ei + hj * ej) + f(x - hi * ei - hj * ej))
                                / (4.0 * hi * hj))

            out[i, j] = out[j, i] = float(_richardson(second))
    return out


def _reml_theta(reml: _Reml, start: float) -> float:
    """θ minimising the profiled REML criterion on [0, ∞), starting near `start`; exactly 0 when
    the boundary is the optimum (as lme4's bounded optimiser returns)."""
    from scipy import optimize

    start = max(float(start), 0.0) if math.isfinite(start) else 1.0
    hi = max(10.0, 4.0 * start)
    grid = np.unique(np.concatenate([[0.0, start], np.geomspace(1e-4, hi, 60)]))
    values = np.array([reml.profiled(float(t)) for t in grid])
    k = int(np.argmin(values))
    lo_b, hi_b = float(grid[max(k - 1, 0)]), float(grid[min(k + 1, grid.size - 1)])
    best = float(grid[k])
    if hi_b > lo_b:
        res = optimize.minimize_scalar(reml.profiled, bounds=(lo_b, hi_b), method="bounded",
                                       options={"xatol": 1e-10})
        if float(res.fun) < reml.profiled(best):
            best = float(res.x)
    if reml.profiled(0.0) <= reml.profiled(best) + 1e-12:
        return 0.0
    return best


def fit_random_intercept(y: np.ndarray, x: np.ndarray, groups: np.ndarray,
                         theta_start: float = 1.0) -> RandomInterceptFit:
    """REML fit of `y ~ x + (1 | groups)` and lmerTest's Satterthwaite df for every coefficient.

    `theta_start` (σ_participant / σ, e.g. from statsmodels' MixedLM) seeds the 1-D search of the
    profiled REML criterion; the search settles a boundary optimum at exactly θ = 0.
    """
    reml = _Reml(y, x, groups)
    if reml.n <= reml.p:
        raise ValueError(f"{reml.n} observations for {reml.p} fixed effects: no residual df")
    theta = _reml_theta(reml, theta_start)
    sigma = reml.sigma_hat(theta)
    beta, cov = reml.beta_cov(theta, sigma)
    varpar = np.array([theta, sigma])
    hess = _hessian(lambda v: reml.deviance(float(v[0]), float(v[1])), varpar)
    evals, evecs = np.linalg.eigh(hess)
    pos = evals > 1e-8  # lmerTest: the inverse over the positive eigenvalues
    a = 2.0 * (evecs[:, pos] / evals[pos]) @ evecs[:, pos].T
    jac = _jacobian(lambda v: reml.beta_cov(float(v[0]), float(v[1]))[1], varpar)
    grads = jac.reshape(reml.p, reml.p, varpar.size)  # d Cov[i, j] / d varpar_k
    df = np.empty(reml.p)
    for i in range(reml.p):
        g = grads[i, i, :]
        denom = float(g @ a @ g)
        df[i] = 2.0 * cov[i, i] ** 2 / denom if denom > 0 else math.inf
    return RandomInterceptFit(beta, cov, theta, sigma, df, reml.profiled(theta))
