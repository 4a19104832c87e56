"""Cramér–Wold distance between a sample and a Gaussian mixture with unit variances, in closed form.

Following Tabor et al. (2018, Cramér–Wold AutoEncoder) as used by SeGMA (Śmieja et al. 2020): both
distributions are projected onto every direction v of the unit sphere, each 1D projection is smoothed
with a Gaussian kernel of variance `gamma`, and the squared L2 distance between the smoothed 1D
densities is averaged over directions. For a sample z_1..z_n and a mixture (1/K) Σ_k N(μ_k, I) in R^D,
with φ_D(s) = E_v[exp(-s (v·e)^2)] = 1F1(1/2; D/2; -s):

    d²(Z, M) =   1/(2√(πγ))       mean_ij φ_D(|z_i - z_j|² / (4γ))
               + 1/(2√(π(1+γ)))   mean_kl φ_D(|μ_k - μ_l|² / (4(1+γ)))
               - 2/√(2π(1+2γ))    mean_ik φ_D(|z_i - μ_k|² / (2(1+2γ)))

(each term is the integral of a product of two 1D Gaussians). φ_D is exact: exp(-s) for D = 1,
i0e(s/2) for D = 2, and Gauss–Jacobi quadrature of the density of v·e, ∝ (1 - t²)^((D-3)/2), for D ≥ 3.

Bandwidth: Silverman's rule of thumb for a unit-variance 1D projection, γ = (4 / (3n))^(2/5), with n
the sample size (the CWAE choice).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import torch
from scipy.special import roots_jacobi

QUADRATURE_NODES = 64


def silverman_gamma(n: int) -> float:
    """Kernel variance γ = (4 / (3n))^(2/5) for a sample of size n."""
    if n < 1:
        raise ValueError(f"the sample must hold at least one point; got n={n}")
    return (4.0 / (3.0 * n)) ** 0.4


@lru_cache(maxsize=None)
def _jacobi(dim: int) -> tuple[np.ndarray, np.ndarray]:
    a = (dim - 3) / 2.0
    nodes, weights = roots_jacobi(QUADRATURE_NODES, a, a)
    return nodes**2, weights / weights.sum()


def phi(s: torch.Tensor, dim: int) -> torch.Tensor:
    """φ_D(s) = E_v[exp(-s (v·e)²)] over directions v uniform on the unit sphere of R^dim."""
    if dim < 1:
        raise ValueError(f"dimension must be >= 1; got {dim}")
    if dim == 1:
        return torch.exp(-s)
    if dim == 2:
        return torch.special.i0e(s / 2.0)
    t2, w = _jacobi(dim)
    t2_t = torch.as_tensor(t2, dtype=s.dtype)
    w_t = torch.as_tensor(w, dtype=s.dtype)
    return (torch.exp(-s.unsqueeze(-1) * t2_t) * w_t).sum(-1)


def _sq_dists(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return ((a.unsqueeze(1) - b.unsqueeze(0)) ** 2).sum(-1)


def cramer_wold_sq(z: torch.Tensor, means: torch.Tensor, gamma: float | None = None) -> torch.Tensor:
    """Squared Cramér–Wold distance between sample z (n, D) and the mixture (1/K) Σ N(means_k, I)."""
    if z.ndim != 2 or means.ndim != 2 or z.shape[1] != means.shape[1]:
        raise ValueError(f"need z (n, D) and means (K, D); got {tuple(z.shape)}, {tuple(means.shape)}")
    dim = z.shape[1]
    g = silverman_gamma(z.shape[0]) if gamma is None else float(gamma)
    zz = phi(_sq_dists(z, z) / (4 * g), dim).mean() / (2 * math.sqrt(math.pi * g))
    mm = phi(_sq_dists(means, means) / (4 * (1 + g)), dim).mean() / (2 * math.sqrt(math.pi * (1 + g)))
    zm = phi(_sq_dists(z, means) / (2 * (1 + 2 * g)), dim).mean() / math.sqrt(2 * math.pi * (1 + 2 * g))
    return zz + mm - 2 * zm
