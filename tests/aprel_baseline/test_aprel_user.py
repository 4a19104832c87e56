"""The simulated softmax user answers with P(A) = exp(βR_A) / (exp(βR_A) + exp(βR_B))."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aprel_baseline import SoftmaxUser


def test_probability_is_the_softmax_of_rewards() -> None:
    user = SoftmaxUser([3.0, 4.0], beta=2.0, rng=0)  # scaled to unit norm: w = (0.6, 0.8)
    np.testing.assert_allclose(user.w, [0.6, 0.8])
    r_a, r_b = 0.6 * 1.0, 0.8 * 1.0
    expected = math.exp(2 * r_a) / (math.exp(2 * r_a) + math.exp(2 * r_b))
    assert user.probability_first([1.0, 0.0], [0.0, 1.0]) == pytest.approx(expected)
    assert user.probability_first([0.0, 1.0], [0.0, 1.0]) == 0.5


def test_choice_frequencies_match_the_model_and_are_reproducible() -> None:
    user = SoftmaxUser([1.0, 0.0], rng=np.random.default_rng(4))
    choices = [user.choose([1.0, 0.0], [0.0, 0.0]) for _ in range(4000)]
    p_first = 1 / (1 + math.exp(-1.0))
    assert set(choices) <= {0, 1}
    assert abs(choices.count(0) / 4000 - p_first) < 0.03
    again = SoftmaxUser([1.0, 0.0], rng=np.random.default_rng(4))
    assert [again.choose([1.0, 0.0], [0.0, 0.0]) for _ in range(4000)] == choices


def test_a_sharp_user_picks_the_better_trajectory() -> None:
    user = SoftmaxUser([0.0, -1.0], beta=50.0, rng=1)
    assert all(user.choose([0.0, 0.0], [0.0, 1.0]) == 0 for _ in range(50))


@pytest.mark.parametrize(
    ("w", "beta", "message"),
    [([0.0, 0.0], 1.0, "non-zero"), ([np.nan, 1.0], 1.0, "NaN"), ([[1.0]], 1.0, "1-D"), ([1.0], 0.0, "beta")],
)
def test_bad_user_parameters(w, beta: float, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        SoftmaxUser(w, beta=beta, rng=0)


def test_bad_query_features() -> None:
    user = SoftmaxUser([1.0, 0.0], rng=0)
    with pytest.raises(ValueError, match=r"f_b must have shape \(2,\)"):
        user.choose([1.0, 0.0], [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="f_a contains NaN"):
        user.choose([np.nan, 0.0], [1.0, 0.0])
