"""The softmax (Bradley–Terry) user model over a linear reward R(ξ) = w·φ(ξ), and a simulated user."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.special import expit

from aprel_baseline._checks import as_feature_vector, as_unit_vector, check_beta, make_rng


def prob_first(w: np.ndarray, f_a: np.ndarray, f_b: np.ndarray, beta: float = 1.0) -> np.ndarray:
    """P(A preferred over B) = exp(βR_A) / (exp(βR_A) + exp(βR_B)), broadcast over leading axes of w."""
    return expit(beta * (np.asarray(w) @ (np.asarray(f_a) - np.asarray(f_b))))


class SoftmaxUser:
    """A simulated participant answering queries with the softmax model for a fixed true w.

    `w_true` is scaled to unit norm (the reward lives on the unit sphere; use `beta` for how sharp
    the answers are). `rng` (numpy Generator, int seed, or None) draws each answer and nothing else.
    """

    def __init__(self, w_true: Any, beta: float = 1.0, rng: Any = None) -> None:
        self.w = as_unit_vector(w_true, "w_true")
        self.beta = check_beta(beta)
        self.rng = make_rng(rng)

    def probability_first(self, f_a: Any, f_b: Any) -> float:
        """Probability that this user prefers trajectory A (features `f_a`) over B."""
        dim = self.w.size
        a = as_feature_vector(f_a, dim, "f_a")
        b = as_feature_vector(f_b, dim, "f_b")
        return float(prob_first(self.w, a, b, self.beta))

    def choose(self, f_a: Any, f_b: Any) -> int:
        """Answer a query: 0 if A is preferred, 1 if B is (one uniform draw from `rng`)."""
        return 0 if self.rng.random() < self.probability_first(f_a, f_b) else 1
