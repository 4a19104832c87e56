"""Sampling-based belief over the reward weights w, by Metropolis–Hastings on the unit sphere.

The chain follows APReL's defaults (SPEC §5): after each answer it is rerun on *all* answers for
`burnin + n_samples * thin` steps, starting from the previous estimate; every `thin`-th state after
the burn-in is kept. A proposal is the current state plus Gaussian noise (σ = `proposal_std`),
renormalised to the unit sphere; the prior is uniform on the unit ball (so constant on the sphere);
the likelihood is the product of the softmax probabilities of every answer.

Randomness (all from the `rng` given): with no answers, `n_samples` i.i.d. draws uniform on the
sphere (the prior, sampled exactly); on every update, first a `(steps, dim)` block of proposal
noise, then `steps` uniforms for the accept tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from aprel_baseline._checks import as_feature_vector, check_beta, check_preferred, make_rng


@dataclass(frozen=True)
class Answer:
    """One answered query: features of the two trajectories shown and which was preferred (0/1)."""

    f_a: np.ndarray
    f_b: np.ndarray
    preferred: int

    @property
    def difference(self) -> np.ndarray:
        """φ(preferred) − φ(other): the likelihood of the answer is σ(β w·difference)."""
        return self.f_a - self.f_b if self.preferred == 0 else self.f_b - self.f_a


def log_likelihood(w: np.ndarray, differences: np.ndarray, beta: float) -> np.ndarray:
    """Σ_k log σ(β w·d_k) for w of shape (dim,) or (m, dim); `differences` is (K, dim)."""
    z = beta * (np.asarray(w) @ differences.T)
    return -np.logaddexp(0.0, -z).sum(axis=-1)


def _positive_int(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _uniform_on_sphere(rng: np.random.Generator, n: int, dim: int) -> np.ndarray:
    x = rng.standard_normal((n, dim))
    norms = np.linalg.norm(x, axis=1, keepdims=True)
    norms[norms == 0.0] = 1.0
    return x / norms


class SamplingBelief:
    """Posterior samples of a unit-norm reward vector w given the answers so far."""

    def __init__(
        self,
        dim: int,
        n_samples: int = 100,
        burnin: int = 200,
        thin: int = 20,
        proposal_std: float = 0.05,
        beta: float = 1.0,
        rng: Any = None,
    ) -> None:
        self.dim = _positive_int(dim, "dim", 1)
        self.n_samples = _positive_int(n_samples, "n_samples", 1)
        self.burnin = _positive_int(burnin, "burnin", 0)
        self.thin = _positive_int(thin, "thin", 1)
        std = float(proposal_std)
        if not math.isfinite(std) or std <= 0:
            raise ValueError(f"proposal_std must be a positive finite number, got {proposal_std!r}")
        self.proposal_std = std
        self.beta = check_beta(beta)
        self.rng = make_rng(rng)
        self._answers: list[Answer] = []
        self._differences = np.empty((0, self.dim))
        self.acceptance_rate: float | None = None
        self._samples = _uniform_on_sphere(self.rng, self.n_samples, self.dim)

    @property
    def samples(self) -> np.ndarray:
        """(n_samples, dim) unit-norm posterior samples (a copy)."""
        return self._samples.copy()

    @property
    def answers(self) -> list[Answer]:
        """The answers so far, oldest first (a copy of the list)."""
        return list(self._answers)

    history = answers

    @property
    def mean(self) -> np.ndarray:
        """The estimate of w: the normalised sample mean (the first sample if the mean is zero)."""
        m = self._samples.mean(axis=0)
        norm = float(np.linalg.norm(m))
        return m / norm if norm > 1e-12 else self._samples[0].copy()

    def update(self, f_a: Any, f_b: Any, preferred: int) -> None:
        """Record that trajectory `preferred` (0: f_a, 1: f_b) was chosen and resample on all answers."""
        a = as_feature_vector(f_a, self.dim, "f_a")
        b = as_feature_vector(f_b, self.dim, "f_b")
        a.flags.writeable = b.flags.writeable = False  # as_feature_vector copied them: freeze the record
        answer = Answer(a, b, check_preferred(preferred))
        self._answers.append(answer)
        self._differences = np.vstack([self._differences, answer.difference[None, :]])
        self._samples, self.acceptance_rate = self._run_chain(self.mean)

    def _run_chain(self, start: np.ndarray) -> tuple[np.ndarray, float]:
        """Metropolis–Hastings from `start`; returns the kept states and the acceptance rate."""
        n_steps = self.burnin + self.n_samples * self.thin
        noise = self.rng.normal(0.0, self.proposal_std, size=(n_steps, self.dim))
        log_u = np.log(self.rng.random(n_steps))
        scaled = self.beta * self._differences  # (K, dim): log-lik of w is -Σ log(1 + exp(-scaled @ w))
        current = start
        current_ll = float(-np.logaddexp(0.0, -(scaled @ current)).sum())
        kept = np.empty((self.n_samples, self.dim))
        accepted = 0
        for t in range(n_steps):
            proposal = current + noise[t]
            norm = math.sqrt(float(proposal @ proposal))
            if norm > 0.0:  # a proposal at the origin has no direction: reject it
                proposal = proposal / norm
                proposal_ll = float(-np.logaddexp(0.0, -(scaled @ proposal)).sum())
                if log_u[t] < proposal_ll - current_ll:
                    current, current_ll = proposal, proposal_ll
                    accepted += 1
            done = t + 1 - self.burnin
            if done > 0 and done % self.thin == 0:
                kept[done // self.thin - 1] = current
        return kept, accepted / n_steps
