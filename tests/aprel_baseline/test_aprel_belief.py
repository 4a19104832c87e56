"""The Metropolis–Hastings belief: equals the loop reference, learns from answers, is deterministic."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import aprel_baseline.belief as belief_module
from aprel_baseline import SamplingBelief, select_query
from aprel_baseline.belief import log_likelihood


def _answers(rng: np.random.Generator, dim: int, k: int) -> list[tuple[np.ndarray, np.ndarray, int]]:
    return [(rng.normal(size=dim), rng.normal(size=dim), int(rng.integers(2))) for _ in range(k)]


def test_initial_belief_samples_the_uniform_prior_on_the_sphere() -> None:
    belief = SamplingBelief(3, n_samples=4000, rng=0)
    samples = belief.samples
    assert samples.shape == (4000, 3)
    np.testing.assert_allclose(np.linalg.norm(samples, axis=1), 1.0)
    assert np.abs(samples.mean(axis=0)).max() < 0.05  # no preferred direction
    assert belief.answers == [] and np.linalg.norm(belief.mean) == pytest.approx(1.0)


def test_log_likelihood_vectorised_over_answers_equals_loop(loop_ref) -> None:
    rng = np.random.default_rng(1)
    answers = _answers(rng, 3, 6)
    belief = SamplingBelief(3, beta=2.5, rng=0)
    for f_a, f_b, preferred in answers:
        belief.update(f_a, f_b, preferred)
    differences = np.array([a.difference for a in belief.answers])
    for w in rng.normal(size=(5, 3)):
        assert log_likelihood(w, differences, 2.5) == pytest.approx(loop_ref.loop_log_likelihood(w, answers, 2.5))


@pytest.mark.parametrize("dim", [1, 2, 4])
def test_chain_equals_loop_reference_with_the_same_draws(loop_ref, dim: int) -> None:
    rng = np.random.default_rng(dim)
    answers = _answers(rng, dim, 5)
    belief = SamplingBelief(dim, n_samples=30, burnin=40, thin=5, proposal_std=0.3, beta=1.5, rng=7)
    for f_a, f_b, preferred in answers[:-1]:
        belief.update(f_a, f_b, preferred)
    start, rng_before = belief.mean, copy.deepcopy(belief.rng)
    belief.update(*answers[-1])
    expected = loop_ref.loop_metropolis_hastings(answers, start, 30, 40, 5, 0.3, 1.5, rng_before)
    np.testing.assert_allclose(belief.samples, expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(belief.samples, axis=1), 1.0)
    assert len(belief.answers) == 5 and belief.history == belief.answers


def test_default_chain_length_and_answers_recorded() -> None:
    belief = SamplingBelief(2, rng=0)
    assert (belief.n_samples, belief.burnin, belief.thin, belief.proposal_std, belief.beta) == (100, 200, 20, 0.05, 1.0)
    belief.update([1.0, 0.0], [0.0, 1.0], 1)
    assert belief.samples.shape == (100, 2)
    (answer,) = belief.answers
    np.testing.assert_array_equal(answer.f_a, [1.0, 0.0])
    assert answer.preferred == 1 and list(answer.difference) == [-1.0, 1.0]
    assert 0.0 < belief.acceptance_rate <= 1.0


def test_consistent_answers_move_the_mean_towards_the_preferred_feature() -> None:
    belief = SamplingBelief(2, rng=3)
    for _ in range(12):
        belief.update([0.0, 1.0], [1.0, 0.0], 0)  # always prefers more of feature 2
        belief.update([0.0, 0.0], [0.0, 1.0], 1)
    assert belief.mean[1] > 0.9


def test_same_seed_same_queries_and_samples() -> None:
    pool = np.random.default_rng(0).random((40, 2))

    def run(seed: int) -> tuple[list[tuple[int, int]], np.ndarray]:
        belief = SamplingBelief(2, rng=np.random.default_rng(seed))
        queries = []
        for k in range(4):
            i, j = select_query(belief, pool)
            queries.append((i, j))
            belief.update(pool[i], pool[j], k % 2)
        return queries, belief.samples

    q1, s1 = run(11)
    q2, s2 = run(11)
    _, s3 = run(12)
    assert q1 == q2
    np.testing.assert_array_equal(s1, s2)
    assert not np.array_equal(s1, s3)


@pytest.mark.parametrize("preferred", [2, -1, 0.5, "0", None, True])
def test_preferred_must_be_zero_or_one(preferred) -> None:
    belief = SamplingBelief(2, rng=0)
    with pytest.raises(ValueError, match="preferred"):
        belief.update([0.0, 1.0], [1.0, 0.0], preferred)
    assert belief.answers == []


@pytest.mark.parametrize(
    ("f_a", "f_b", "message"),
    [([np.nan, 1.0], [1.0, 0.0], "f_a contains NaN"), ([0.0, 1.0], [1.0, np.inf], "f_b contains NaN"),
     ([0.0, 1.0, 2.0], [1.0, 0.0], r"f_a must have shape \(2,\)"), ([0.0, 1.0], 1.0, r"f_b must have shape")],
)
def test_bad_features_are_refused_without_recording(f_a, f_b, message: str) -> None:
    belief = SamplingBelief(2, rng=0)
    with pytest.raises(ValueError, match=message):
        belief.update(f_a, f_b, 0)
    assert belief.answers == []


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"dim": 0}, "dim"), ({"dim": 2.0}, "dim"), ({"n_samples": 0}, "n_samples"), ({"burnin": -1}, "burnin"),
     ({"thin": 0}, "thin"), ({"proposal_std": 0.0}, "proposal_std"), ({"proposal_std": np.nan}, "proposal_std"),
     ({"beta": -1.0}, "beta"), ({"beta": "x"}, "beta"), ({"rng": "seed"}, "rng")],
)
def test_bad_parameters(kwargs: dict, message: str) -> None:
    args = {"dim": 2, **kwargs}
    with pytest.raises(ValueError, match=message):
        SamplingBelief(**args)


def test_long_chain_matches_the_exact_posterior_on_the_circle() -> None:
    # In 2-D the posterior over the angle of w can be computed on a grid; the chain must agree.
    rng = np.random.default_rng(8)
    belief = SamplingBelief(2, n_samples=3000, burnin=200, thin=5, proposal_std=0.3, rng=9)
    for f_a, f_b, preferred in _answers(rng, 2, 8):
        belief.update(f_a, f_b, preferred)
    angles = np.linspace(-np.pi, np.pi, 7200, endpoint=False)
    grid = np.column_stack([np.cos(angles), np.sin(angles)])
    ll = log_likelihood(grid, np.array([a.difference for a in belief.answers]), 1.0)
    weights = np.exp(ll - ll.max())
    exact_mean = (weights[:, None] * grid).sum(axis=0) / weights.sum()
    np.testing.assert_allclose(belief.samples.mean(axis=0), exact_mean, atol=0.05)


def test_recorded_answers_are_copies_that_cannot_be_changed() -> None:
    f_a, f_b = np.array([0.0, 1.0]), np.array([1.0, 0.0])
    belief = SamplingBelief(2, rng=0)
    belief.update(f_a, f_b, 0)
    f_a[0] = 5.0  # the caller's array stays writable and the record does not follow it
    (answer,) = belief.answers
    np.testing.assert_array_equal(answer.f_a, [0.0, 1.0])
    with pytest.raises(ValueError):
        answer.f_a[0] = 3.0


def _exact_chain(belief: SamplingBelief, start: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """The chain as written before issue 18: every accept test on the exact (numpy) likelihoods."""
    import math

    n_steps = belief.burnin + belief.n_samples * belief.thin
    noise = rng.normal(0.0, belief.proposal_std, size=(n_steps, belief.dim))
    log_u = np.log(rng.random(n_steps))
    scaled = belief.beta * np.array([a.difference for a in belief.answers])
    current = start
    current_ll = float(-np.logaddexp(0.0, -(scaled @ current)).sum())
    kept, accepted = np.empty((belief.n_samples, belief.dim)), 0
    for t in range(n_steps):
        proposal = current + noise[t]
        norm = math.sqrt(float(proposal @ proposal))
        if norm > 0.0:
            proposal = proposal / norm
            proposal_ll = float(-np.logaddexp(0.0, -(scaled @ proposal)).sum())
            if log_u[t] < proposal_ll - current_ll:
                current, current_ll = proposal, proposal_ll
                accepted += 1
        done = t + 1 - belief.burnin
        if done > 0 and done % belief.thin == 0:
            kept[done // belief.thin - 1] = current
    return kept, accepted / n_steps


@pytest.mark.parametrize("margin", [belief_module._DECISION_MARGIN, -1.0, np.inf])
def test_chain_is_bit_identical_to_the_exact_likelihood_chain(monkeypatch, margin: float) -> None:
    """Issue 18: the accept tests run on plain-float likelihoods and fall back to the exact ones
    when too close to call. Kept states and acceptance rate must be those of the exact chain, bit
    for bit: with the shipped margin, never falling back (-1) and always falling back (inf).
    Includes answers with zero difference (every likelihood ties) and sharp betas."""
    monkeypatch.setattr(belief_module, "_DECISION_MARGIN", margin)
    rng = np.random.default_rng(5)
    for trial in range(12):
        dim, beta = 1 + trial % 4, (0.1, 1.0, 20.0, 300.0)[trial % 4]
        belief = SamplingBelief(dim, n_samples=15, burnin=25, thin=3, proposal_std=0.2, beta=beta, rng=trial)
        for k in range(1 + trial % 6):
            f_a = rng.normal(size=dim)
            f_b = f_a.copy() if trial % 5 == 0 else rng.normal(size=dim)
            start, rng_before = belief.mean, copy.deepcopy(belief.rng)
            belief.update(f_a, f_b, int(rng.integers(2)))
            kept, rate = _exact_chain(belief, start, rng_before)
            assert np.array_equal(belief.samples, kept), (trial, k)
            assert belief.acceptance_rate == rate
