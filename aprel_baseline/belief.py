"""Sampling-based belief over the reward weights w, by Metropolis–Hastings on the unit sphere.

The chain follows APReL's defaults (SPEC §5): after each answer it is rerun on *all* answers for
`burnin + n_samples * thin` steps, starting from the previous estimate; every `thin`-th state after
the burn-in is kept. A proposal is the current state plus Gaussian noise (σ = `proposal_std`),
renormalised to the unit sphere; the prior is uniform on the unit ball (so constant on the sphere);
the likelihood is the product of the softmax probabilities of every answer.

Randomness (all from the `rng` given): with no answers, `n_samples` i.i.d. draws uniform on the
sphere (the prior, sampled exactly); on every update, first a `(steps, dim)` block of proposal
noise, then `steps` uniforms for the accept tests.

Speed: each step's accept test compares log u with the log-likelihood difference computed in
plain floats (`_approx_log_likelihood`, within ~1e-12 of `log_likelihood`); only when the two
sides are closer than `_DECISION_MARGIN` are both likelihoods computed the exact way. So every
decision, and every kept state, is the one of the exact computation (the tests replay chains
against it bit for bit), at about half the cost per step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from aprel_baseline._checks import as_feature_vector, check_beta, check_preferred, make_rng

# An accept test closer than this to its threshold is redone with the exact likelihoods: the
# plain-float log-likelihood differs from the exact one by rounding only (~1e-12 for any size).
_DECISION_MARGIN = 1e-7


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


def _exact_log_likelihood(w: np.ndarray, scaled: np.ndarray) -> float:
    """Σ_k log σ(scaled_k · w): the chain's exact log-likelihood (`scaled` = β · differences)."""
    return float(-np.logaddexp(0.0, -(scaled @ w)).sum())


def _approx_log_likelihood(w: np.ndarray, scaled: np.ndarray) -> float:
    """`_exact_log_likelihood` up to rounding, in plain floats (faster for a handful of answers):
    log σ(z) = −(max(−z, 0) + log1p(exp(−|z|)))."""
    total = 0.0
    for z in scaled.dot(w).tolist():
        total -= (-z if z < 0.0 else 0.0) + math.log1p(math.exp(-abs(z)))
    return total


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
        current_ll = _approx_log_likelihood(current, scaled)
        exact_current_ll: float | None = None  # computed only when a test is too close to call
        kept = np.empty((self.n_samples, self.dim))
        accepted = 0
        log_u = log_u.tolist()
        for t in range(n_steps):
            proposal = current + noise[t]
            # ndarray.dot of two vectors is the same BLAS dot as `@` (bit for bit), with less overhead
            norm = math.sqrt(float(proposal.dot(proposal)))
            if norm > 0.0:  # a proposal at the origin has no direction: reject it
                proposal = proposal / norm
                proposal_ll = _approx_log_likelihood(proposal, scaled)
                margin = log_u[t] - (proposal_ll - current_ll)
                if abs(margin) > _DECISION_MARGIN:
                    accept, exact_proposal_ll = margin < 0.0, None
                else:  # too close to call on rounded values: decide on the exact likelihoods
                    if exact_current_ll is None:
                        exact_current_ll = _exact_log_likelihood(current, scaled)
                    exact_proposal_ll = _exact_log_likelihood(proposal, scaled)
                    accept = log_u[t] < exact_proposal_ll - exact_current_ll
                if accept:
                    current, current_ll, exact_current_ll = proposal, proposal_ll, exact_proposal_ll
                    accepted += 1
            done = t + 1 - self.burnin
            if done > 0 and done % self.thin == 0:
                kept[done // self.thin - 1] = current
        return kept, accepted / n_steps
