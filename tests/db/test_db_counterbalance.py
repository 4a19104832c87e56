"""Counterbalancing: Williams designs and the least-used-order assignment under withdrawals."""

from __future__ import annotations

from collections import Counter
from itertools import pairwise

import numpy as np
import pytest

from db.counterbalance import assign_order_index, condition_orders, williams_rows


def test_two_conditions_give_both_orders() -> None:
    assert condition_orders(["pecan", "aprel"]) == [["pecan", "aprel"], ["aprel", "pecan"]]


def test_single_condition_has_one_order() -> None:
    assert condition_orders(["pecan"]) == [["pecan"]]


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6, 7])
def test_williams_square_is_balanced(n: int) -> None:
    rows = williams_rows(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    for row in rows:
        assert sorted(row) == list(range(n))
    # every condition equally often in every position
    for pos in range(n):
        counts = Counter(row[pos] for row in rows)
        assert set(counts.values()) == {len(rows) // n}
    # every ordered pair (a immediately followed by b) equally often
    follow = Counter(p for row in rows for p in pairwise(row))
    assert len(follow) == n * (n - 1)
    assert len(set(follow.values())) == 1


def test_alternates_without_withdrawals() -> None:
    active: list[int] = []
    for _ in range(6):
        active.append(assign_order_index(active, 2))
    assert active == [0, 1, 0, 1, 0, 1]


def test_least_used_order_repairs_a_withdrawal() -> None:
    # orders 0,1,0,1 assigned; the two participants on order 0 withdraw
    assert assign_order_index([1, 1], 2) == 0
    assert assign_order_index([0, 1, 1], 2) == 0
    assert assign_order_index([0, 0, 1], 2) == 1


@pytest.mark.parametrize("n_orders", [2, 6])
@pytest.mark.parametrize("seed", range(5))
def test_stays_balanced_with_random_withdrawals(n_orders: int, seed: int) -> None:
    """Across 1–50 enrollments with a withdrawal before some of them, max - min count <= 1."""
    rng = np.random.default_rng(seed)  # controls which participants withdraw, and when
    active: list[int] = []  # order index of each participant still taking part
    withdrawals = 0
    for enrolled in range(1, 51):
        if active and rng.random() < 0.3:
            active.pop(int(rng.integers(len(active))))
            withdrawals += 1
        active.append(assign_order_index(active, n_orders))
        counts = [active.count(i) for i in range(n_orders)]
        assert max(counts) - min(counts) <= 1, (enrolled, counts)
    assert withdrawals > 5  # the scenario did exercise withdrawals


def test_bad_input_is_named() -> None:
    with pytest.raises(ValueError, match="non-empty"):
        condition_orders([])
    with pytest.raises(ValueError, match="repeated: pecan"):
        condition_orders(["pecan", "pecan"])
    with pytest.raises(ValueError, match="0..1"):
        assign_order_index([0, 2], 2)
    with pytest.raises(ValueError, match="n_orders"):
        assign_order_index([], 0)
