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
# Smallest exponent the quadrature evaluates (see `_Quadrature.forward`).
EXP_FLOOR = -80.0


def silverman_gamma(n: int) -> float:
    """Kernel variance γ = (4 / (3n))^(2/5) for a sample of size n."""
    if n < 1:
        raise ValueError(f"the sample must hold at least one point; got n={n}")
    return (4.0 / (3.0 * n)) ** 0.4


@lru_cache(maxsize=None)
def _jacobi(dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Squared Gauss–Jacobi nodes t² and weights (summing to 1) of the density of v·e. The nodes
    are symmetric (±t), so each t² is kept once with the weights of both: half the exponentials."""
    a = (dim - 3) / 2.0
    nodes, weights = roots_jacobi(QUADRATURE_NODES, a, a)
    half = QUADRATURE_NODES // 2
    t2 = nodes[:half] ** 2  # nodes ascend: the first half are the negative ones
    w = weights[:half] + weights[::-1][:half]
    if QUADRATURE_NODES % 2:  # the middle node t = 0
        t2, w = np.append(t2, 0.0), np.append(w, weights[half])
    return t2, w / weights.sum()


class _Quadrature(torch.autograd.Function):
    """φ_D(s) = Σ_k w_k exp(-s t²_k) with its derivative -Σ_k w_k t²_k exp(-s t²_k) computed from
    the same exponentials (one matrix product each way, no per-node intermediate gradients).
    `neg_t2` is -t², `wt2` w·t², made once with the nodes (`_jacobi_tensors`; s·(-t²) is (-s)·t²
    bit for bit, one negation fewer a call)."""

    @staticmethod
    def forward(ctx, s: torch.Tensor, neg_t2: torch.Tensor, w: torch.Tensor, wt2: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        # exponents below EXP_FLOOR are raised to it: exp of such a number is subnormal or zero,
        # and the vectorised exp takes a slow path for those (2.4x the time of a step's kernel
        # on far-apart latents); exp(-80) = 1.8e-35 is below float32 resolution of any φ here
        e = (s.unsqueeze(-1) * neg_t2).clamp_(min=EXP_FLOOR).exp_()
        ctx.save_for_backward(e, wt2)  # saved, not ctx attributes: autograd frees e after backward
        return e @ w

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor, None, None, None]:  # type: ignore[override]
        e, wt2 = ctx.saved_tensors
        return -grad * (e @ wt2), None, None, None


def phi(s: torch.Tensor, dim: int) -> torch.Tensor:
    """φ_D(s) = E_v[exp(-s (v·e)²)] over directions v uniform on the unit sphere of R^dim."""
    if dim < 1:
        raise ValueError(f"dimension must be >= 1; got {dim}")
    if dim == 1:
        return torch.exp(-s)
    if dim == 2:
        return torch.special.i0e(s / 2.0)
    return _Quadrature.apply(s, *_jacobi_tensors(dim, s.dtype))


@lru_cache(maxsize=None)
def _jacobi_tensors(dim: int, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """-t², w and w·t² (the derivative's weights) of `_jacobi(dim)` as tensors of `dtype`, made once
    (a SeGMA step evaluates φ three times). Read-only: the quadrature never writes to them."""
    t2, w = _jacobi(dim)
    t2, w = torch.as_tensor(t2, dtype=dtype), torch.as_tensor(w, dtype=dtype)
    return -t2, w, w * t2


def _sq_dists(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return ((a.unsqueeze(1) - b.unsqueeze(0)) ** 2).sum(-1)


@lru_cache(maxsize=8)
def _pairs(n: int) -> tuple[torch.Tensor, torch.Tensor]:
    i, j = torch.triu_indices(n, n, 1)
    return i, j


def _sum_phi_pairs(z: torch.Tensor, scale: float, dim: int) -> torch.Tensor:
    """Σ_{i<j} φ_D(|z_i - z_j|² / scale) over the n(n-1)/2 unordered pairs of rows of z."""
    i, j = _pairs(z.shape[0])
    s = ((z.index_select(0, i) - z.index_select(0, j)) ** 2).sum(-1) / scale
    return phi(s, dim).sum()


def _mean_phi_within(z: torch.Tensor, scale: float, dim: int) -> torch.Tensor:
    """mean_ij φ_D(|z_i - z_j|² / scale) over all n² ordered pairs, from the n(n-1)/2 pairs i < j
    (φ is symmetric and φ(0) = 1): half the work of the full matrix, the same value."""
    n = z.shape[0]
    return (n + 2.0 * _sum_phi_pairs(z, scale, dim)) / (n * n)


class CramerWold:
    """`cramer_wold_sq` and `cramer_wold_sq_sampled` for a sample of `n` points in R^dim, with the
    bandwidth and every constant of the formula worked out once (a training step calls it with
    the same n and dim thousands of times). The same operations on the same numbers as the
    functions, so the same values bit for bit; no shape checks (the functions make them)."""

    def __init__(self, n: int, dim: int, gamma: float | None = None) -> None:
        g = silverman_gamma(n) if gamma is None else float(gamma)
        self.n, self.dim = n, dim
        self.zz_scale, self.zz_norm = 4 * g, 2 * math.sqrt(math.pi * g)
        self.mm_scale, self.mm_norm = 4 * (1 + g), 2 * math.sqrt(math.pi * (1 + g))
        self.zm_scale, self.zm_norm = 2 * (1 + 2 * g), math.sqrt(2 * math.pi * (1 + 2 * g))

    def _rest(self, zz: torch.Tensor, z: torch.Tensor, means: torch.Tensor) -> torch.Tensor:
        mm = _mean_phi_within(means, self.mm_scale, self.dim) / self.mm_norm
        zm = phi(_sq_dists(z, means) / self.zm_scale, self.dim).mean() / self.zm_norm
        return zz + mm - 2 * zm

    def full(self, z: torch.Tensor, means: torch.Tensor) -> torch.Tensor:
        """d²(Z, M) of all n rows of z (n, dim): `cramer_wold_sq(z, means, gamma)`."""
        return self._rest(_mean_phi_within(z, self.zz_scale, self.dim) / self.zz_norm, z, means)

    def sampled(self, z_batch: torch.Tensor, means: torch.Tensor) -> torch.Tensor:
        """The minibatch estimate of `cramer_wold_sq_sampled(z_batch, means, n)` (the full
        sample's bandwidth, not `gamma`'s)."""
        n, b = self.n, z_batch.shape[0]
        off_diagonal = 2.0 * _sum_phi_pairs(z_batch, self.zz_scale, self.dim) / (b * (b - 1))
        zz = (1.0 / n + (n - 1.0) / n * off_diagonal) / self.zz_norm
        return self._rest(zz, z_batch, means)


def cramer_wold_sq(z: torch.Tensor, means: torch.Tensor, gamma: float | None = None) -> torch.Tensor:
    """Squared Cramér–Wold distance between sample z (n, D) and the mixture (1/K) Σ N(means_k, I)."""
    if z.ndim != 2 or means.ndim != 2 or z.shape[1] != means.shape[1]:
        raise ValueError(f"need z (n, D) and means (K, D); got {tuple(z.shape)}, {tuple(means.shape)}")
    return CramerWold(z.shape[0], z.shape[1], gamma).full(z, means)


def cramer_wold_sq_sampled(z_batch: torch.Tensor, means: torch.Tensor, n: int) -> torch.Tensor:
    """Unbiased minibatch estimate of `cramer_wold_sq(z, means)` for a sample z of n points, from
    `z_batch`: b >= 2 of its rows drawn uniformly without replacement.

    The full distance's sample terms are averages over the points (z–μ term) and over the n² ordered
    pairs (z–z term: the n diagonal pairs give φ(0) = 1, the others a mean over i ≠ j). The batch
    replaces each average over points or distinct pairs by the same average over its own points or
    distinct pairs, whose expectation is the full one; the diagonal share 1/n and the kernel
    variance γ = γ(n) stay those of the full sample. So E[estimate] = d²(Z, M) exactly and one step
    costs O(b²) instead of O(n²). (CWAE computes the distance of each minibatch as a sample of its
    own, γ from the batch size, which differs from the full-sample distance by the diagonal share
    and the bandwidth; here the objective stays the full-batch one in expectation.)
    """
    if z_batch.ndim != 2 or means.ndim != 2 or z_batch.shape[1] != means.shape[1]:
        raise ValueError(f"need z (b, D) and means (K, D); got {tuple(z_batch.shape)}, {tuple(means.shape)}")
    b, dim = z_batch.shape
    if not 2 <= b <= n:
        raise ValueError(f"the batch must hold between 2 and n={n} points; got {b}")
    return CramerWold(n, dim).sampled(z_batch, means)
