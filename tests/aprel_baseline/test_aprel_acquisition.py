"""Query selection: the scores equal the loop reference, degenerate pairs are never asked, bad input fails."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import expit

from aprel_baseline import SamplingBelief, best_trajectory, query_scores, select_query
from aprel_baseline.acquisition import all_pairs, mutual_information, pair_logits, volume_removal


def _belief_with_samples(samples: np.ndarray, beta: float = 1.0) -> SamplingBelief:
    belief = SamplingBelief(samples.shape[1], n_samples=samples.shape[0], beta=beta, rng=0)
    belief._samples = samples / np.linalg.norm(samples, axis=1, keepdims=True)
    return belief


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("acquisition", ["mutual_information", "volume_removal"])
def test_scores_equal_loop_reference(loop_ref, seed: int, acquisition: str) -> None:
    rng = np.random.default_rng(seed)
    dim = 2 + seed % 2
    pool = rng.normal(size=(7, dim)) * (1 + seed)
    belief = _belief_with_samples(rng.normal(size=(9, dim)), beta=0.5 + seed)
    reference = {"mutual_information": loop_ref.loop_mutual_information, "volume_removal": loop_ref.loop_volume_removal}
    expected = reference[acquisition](belief.samples, pool, belief.beta)
    np.testing.assert_allclose(query_scores(belief, pool, acquisition), expected, rtol=1e-9, atol=1e-12)
    assert select_query(belief, pool, acquisition) == loop_ref.loop_select_query(belief.samples, pool, belief.beta, acquisition)


def test_mutual_information_finite_when_probabilities_are_zero_or_one(loop_ref) -> None:
    # Reward gaps of ~1e4: most p_m are exactly 0.0 or 1.0 in floating point.
    pool = np.array([[0.0, 0.0], [1e4, 0.0], [0.0, 1e4], [1e4, 1e4]])
    belief = _belief_with_samples(np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.6, 0.8]]))
    first, second = all_pairs(4)
    p = expit(pair_logits(pool @ belief.samples.T, first, second))
    assert (p == 0.0).any() and (p == 1.0).any()
    scores = query_scores(belief, pool)
    assert np.all(np.isfinite(scores))
    np.testing.assert_allclose(scores, loop_ref.loop_mutual_information(belief.samples, pool, 1.0), atol=1e-12)
    # All samples certain and in agreement -> no information; certain but split -> H(p̄) bits.
    np.testing.assert_allclose(mutual_information(np.array([[800.0, 800.0], [-800.0, 800.0]])), [0.0, 1.0])


def test_mutual_information_is_bounded_by_one_bit() -> None:
    rng = np.random.default_rng(3)
    scores = query_scores(_belief_with_samples(rng.normal(size=(50, 3)), beta=20.0), rng.normal(size=(30, 3)))
    assert scores.min() >= -1e-12 and scores.max() <= 1.0 + 1e-12


@pytest.mark.parametrize("acquisition", ["mutual_information", "volume_removal", "random"])
def test_identical_trajectories_never_chosen_while_a_distinct_pair_exists(acquisition: str) -> None:
    # Ten copies of one style and one other style: 45 identical pairs, 10 distinct ones.
    pool = np.vstack([np.tile([0.3, 0.7], (10, 1)), [[0.9, 0.1]]])
    for seed in range(20):
        belief = SamplingBelief(2, rng=seed)
        i, j = select_query(belief, pool, acquisition)
        assert i != j and not np.array_equal(pool[i], pool[j])


def test_volume_removal_prefers_an_informative_pair_over_identical_trajectories() -> None:
    # For identical trajectories every p_m = 1/2, so 1 - Σ p̄² = 1/2: the global maximum of the raw
    # objective (the known degeneracy of volume removal). select_query must still ask a real question.
    pool = np.array([[0.5, 0.5], [0.5, 0.5], [0.0, 1.0], [1.0, 0.0]])
    belief = _belief_with_samples(np.array([[1.0, 0.2], [0.9, 0.1], [0.8, -0.3]]))
    scores = query_scores(belief, pool, "volume_removal")
    first, second = all_pairs(4)
    identical = int(np.flatnonzero((first == 0) & (second == 1))[0])
    assert scores[identical] == pytest.approx(0.5)
    i, j = select_query(belief, pool, "volume_removal")
    assert {i, j} != {0, 1}
    assert scores[np.flatnonzero((first == i) & (second == j))[0]] > 0.0


def test_exclude_skips_asked_pairs_in_either_order() -> None:
    rng = np.random.default_rng(0)
    pool = rng.random((6, 2))
    belief = SamplingBelief(2, rng=1)
    asked: list[tuple[int, int]] = []
    for _ in range(15):  # every pair of 6 exactly once
        pair = select_query(belief, pool, exclude=[(j, i) for i, j in asked])
        assert pair not in asked
        asked.append(pair)
    assert len(set(asked)) == 15
    with pytest.raises(ValueError, match="excluded"):
        select_query(belief, pool, exclude=asked)
    with pytest.raises(ValueError, match="exclude"):
        select_query(belief, pool, exclude=[(0, 0)])


def test_zero_variance_feature_is_safe() -> None:
    pool = np.column_stack([np.linspace(0, 1, 8), np.zeros(8)])
    belief = SamplingBelief(2, rng=0)
    for acquisition in ("mutual_information", "volume_removal"):
        assert np.all(np.isfinite(query_scores(belief, pool, acquisition)))
        i, j = select_query(belief, pool, acquisition)
        assert pool[i, 0] != pool[j, 0]


def test_random_acquisition_is_reproducible_and_uses_the_given_rng() -> None:
    pool = np.random.default_rng(0).random((20, 2))
    belief = SamplingBelief(2, rng=0)
    a = [select_query(belief, pool, "random", rng=np.random.default_rng(5)) for _ in range(3)]
    b = [select_query(belief, pool, "random", rng=np.random.default_rng(5)) for _ in range(3)]
    assert a == b
    picks = {select_query(belief, pool, "random") for _ in range(30)}
    assert len(picks) > 10  # draws from the belief's rng move on


def test_best_trajectory_maximises_estimated_reward() -> None:
    pool = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.7, 0.7]])
    assert best_trajectory(_belief_with_samples(np.array([[1.0, 0.05], [1.0, -0.05]])), pool) == 1
    assert best_trajectory(_belief_with_samples(np.array([[0.1, 1.0]])), pool) == 2
    assert best_trajectory(_belief_with_samples(np.array([[1.0, 1.0]])), pool) == 3


@pytest.mark.parametrize(
    ("pool", "kwargs", "message"),
    [
        ([[0.0, np.nan], [1.0, 0.0]], {}, "NaN"),
        ([[0.0, 1.0, 2.0], [1.0, 0.0, 2.0]], {}, r"shape \(n, 2\)"),
        ([0.0, 1.0], {}, r"shape \(n, 2\)"),
        ([[0.2, 0.4], [0.2, 0.4], [0.2, 0.4]], {}, "at least 2 distinct"),
        ([[0.2, 0.4]], {}, "at least 2 distinct"),
        ([[0.0, 1.0], [1.0, 0.0]], {"acquisition": "entropy"}, "unknown acquisition"),
        ([[0.0, 1.0], [1.0, 0.0]], {"exclude": [(0, 5)]}, "exclude"),
    ],
)
def test_bad_input_is_a_clear_value_error(pool, kwargs: dict, message: str) -> None:
    belief = SamplingBelief(2, rng=0)
    with pytest.raises(ValueError, match=message):
        select_query(belief, pool, **kwargs)


def test_bad_input_to_scores_and_best_trajectory() -> None:
    belief = SamplingBelief(2, rng=0)
    with pytest.raises(ValueError, match="unknown acquisition"):
        query_scores(belief, [[0.0, 1.0], [1.0, 0.0]], "random")
    with pytest.raises(ValueError, match="NaN"):
        best_trajectory(belief, [[np.inf, 0.0], [1.0, 0.0]])
    with pytest.raises(ValueError, match="empty"):
        best_trajectory(belief, np.empty((0, 2)))


@pytest.mark.parametrize("acquisition", ["mutual_information", "volume_removal"])
def test_blocked_scoring_equals_one_block(acquisition: str) -> None:
    rng = np.random.default_rng(2)
    pool = rng.random((60, 2))  # 1770 pairs: more than one block
    belief = _belief_with_samples(rng.normal(size=(20, 2)), beta=3.0)
    first, second = all_pairs(60)
    logits = pair_logits(belief.beta * (pool @ belief.samples.T), first, second)
    whole = {"mutual_information": mutual_information, "volume_removal": volume_removal}[acquisition](logits)
    np.testing.assert_allclose(query_scores(belief, pool, acquisition), whole, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("acquisition", ["mutual_information", "volume_removal"])
def test_buffered_scores_are_bit_identical_to_the_allocating_functions(acquisition: str) -> None:
    """Issue 18: `query_scores` reuses work buffers per block of pairs; every score must be the
    same float as the plain functions give on all pairs at once (ties and the study's argmax
    depend on the last bit). Pools larger than one block, a partial last block, rounded pools
    (many exact ties), extreme betas (probabilities 0 and 1)."""
    plain = {"mutual_information": mutual_information, "volume_removal": volume_removal}[acquisition]
    rng = np.random.default_rng(18)
    for n, dim, m, beta, scale in [(40, 4, 100, 1.0, 1.0), (57, 2, 33, 300.0, 1.0), (25, 3, 7, 0.01, 50.0),
                                   (23, 4, 100, 1.0, 0.0), (3, 1, 1, 2.0, 1.0)]:
        pool = rng.normal(size=(n, dim)) * scale if scale else np.round(rng.normal(size=(n, dim)) * 2)
        belief = _belief_with_samples(rng.normal(size=(m, dim)), beta=beta)
        first, second = all_pairs(n)
        expected = plain(pair_logits(belief.beta * (pool @ belief.samples.T), first, second))
        got = query_scores(belief, pool, acquisition)
        assert np.array_equal(got, expected), (n, dim, m, beta, np.max(np.abs(got - expected)))


def test_near_ties_go_to_the_first_entry_whatever_the_last_bits() -> None:
    """Scores differing only in the last bits (what another CPU's BLAS kernel gives mirror-image
    pairs) are a tie, decided by position; a real difference still wins."""
    from aprel_baseline.acquisition import TIE_TOLERANCE, first_best

    best = 0.8
    assert first_best(np.array([0.1, best, np.nextafter(best, 1.0), 0.3])) == 1
    assert first_best(np.array([0.1, np.nextafter(best, 0.0), best, 0.3])) == 1
    assert first_best(np.array([0.1, best, best + 10 * TIE_TOLERANCE, 0.3])) == 2
    assert first_best(np.array([-np.inf, -np.inf, 0.2])) == 2
    assert first_best(np.array([-np.inf, -np.inf])) == 0
    # relative tolerance for large rewards: 1e6 and 1e6 + 1e-5 are a tie
    assert first_best(np.array([1e6, 1e6 + 1e-5])) == 0
