"""Convergence: a simulated softmax user's true w is recovered from 15 mutual-information queries.

Set-up: 50 styles uniform in [-1, 1]², true w uniform on the circle, β = 1, APReL defaults, one
seed per run (pool, w, belief rng, user rng all derived from it). Measured mean cosine similarity
over seeds 0-29: -0.10 before any answer, 0.72 after 5, 0.92 after 10, 0.89 after 15 (one seed of
30 ends at -0.59: its 100 strongly autocorrelated samples sit in a minor posterior mode). Bound
asserted after 15 answers: > 0.8.
"""

from __future__ import annotations

import numpy as np
import pytest

from aprel_baseline import SamplingBelief, SoftmaxUser, select_query

N_ANSWERS = 15
COSINE_BOUND = 0.8


def cosine_curve(seed: int, acquisition: str = "mutual_information", dim: int = 2) -> np.ndarray:
    """cos(belief.mean, w_true) before any answer and after each of N_ANSWERS answers."""
    rng = np.random.default_rng(seed)
    pool = rng.uniform(-1.0, 1.0, size=(50, dim))
    w_true = rng.normal(size=dim)
    w_true /= np.linalg.norm(w_true)
    belief = SamplingBelief(dim, rng=np.random.default_rng([seed, 1]))
    user = SoftmaxUser(w_true, rng=np.random.default_rng([seed, 2]))
    curve = [float(belief.mean @ w_true)]
    for _ in range(N_ANSWERS):
        i, j = select_query(belief, pool, acquisition)
        belief.update(pool[i], pool[j], user.choose(pool[i], pool[j]))
        curve.append(float(belief.mean @ w_true))
    return np.array(curve)


def test_mean_cosine_rises_and_exceeds_bound_after_15_answers() -> None:
    curves = np.array([cosine_curve(seed) for seed in range(30)])
    mean = curves.mean(axis=0)
    assert mean[0] < mean[5] < mean[10]
    assert mean[5] < mean[N_ANSWERS]
    assert mean[N_ANSWERS] > COSINE_BOUND, mean.round(3)


@pytest.mark.slow
def test_mutual_information_beats_random_queries_in_three_dimensions() -> None:
    informed = np.array([cosine_curve(seed, dim=3) for seed in range(30)])[:, -1].mean()
    random = np.array([cosine_curve(seed, "random", dim=3) for seed in range(30)])[:, -1].mean()
    assert informed > random and informed > 0.7, (informed, random)
