"""`pecan.ranks` against scipy: the same ranks and the same |Spearman| bit for bit, ties included
(the benchmark's distances have many: grid styles give few distinct distances)."""

import numpy as np
import pytest
from scipy.spatial.distance import pdist
from scipy.stats import rankdata, spearmanr

from pecan.ranks import abs_spearman, average_ranks


def _samples():
    rng = np.random.default_rng(3)
    for trial in range(60):
        n = int(rng.integers(3, 2000))
        if trial % 3 == 0:  # heavy ties: a few integer levels
            x = rng.integers(0, int(rng.integers(2, 9)), n).astype(float)
        else:
            x = rng.normal(size=n)
        y = rng.normal(size=n).astype(np.float32).astype(np.float64)
        if trial % 2:
            y = np.round(y, 1)
        yield x, y
    # pairwise distances of a 3-level style grid against a latent, as in `monotonicity`
    grid = rng.integers(0, 3, (200, 4)).astype(float)
    yield pdist(grid), pdist(rng.normal(size=(200, 4)))


@pytest.mark.parametrize("x,y", list(_samples()))
def test_ranks_and_spearman_equal_scipy_bit_for_bit(x, y):
    assert np.array_equal(average_ranks(x), rankdata(x))
    assert abs_spearman(x, y) == abs(spearmanr(x, y).statistic)


def test_hand_ranks_with_ties():
    assert average_ranks(np.array([3.0, 1.0, 3.0, 2.0, 3.0])).tolist() == [4.0, 1.0, 4.0, 2.0, 4.0]
    assert average_ranks(np.array([5.0])).tolist() == [1.0]


def test_reversed_order_gives_one_and_constant_gives_nan():
    x = np.arange(10.0)
    assert abs_spearman(x, -x) == pytest.approx(1.0, abs=1e-15)
    assert np.isnan(abs_spearman(x, np.ones(10)))


@pytest.mark.parametrize("bad", [np.array([]), np.zeros((2, 2))])
def test_average_ranks_rejects_empty_or_2d(bad):
    with pytest.raises(ValueError, match="1-D"):
        average_ranks(bad)


def test_abs_spearman_rejects_unequal_lengths():
    with pytest.raises(ValueError, match="one shape"):
        abs_spearman(np.arange(3.0), np.arange(4.0))
