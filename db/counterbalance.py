"""Counterbalanced condition orders.

- Two conditions: the orders [A, B] and [B, A], assigned so that their counts among the
  participants still taking part stay within one of each other (alternation with enrollment,
  repaired after withdrawals).
- More conditions: a balanced Latin square (Williams design): every condition appears once in
  each position and follows every other condition equally often. For an even number n of
  conditions that takes n orders; for odd n, 2n (the square and its mirror image).

No randomness: the assignment is a pure function of the orders already in use.
"""

from __future__ import annotations

from collections import Counter
from numbers import Integral


def _validate_conditions(conditions: list[str]) -> None:
    if not isinstance(conditions, (list, tuple)) or not conditions:
        raise ValueError("conditions must be a non-empty list of method ids")
    bad = [c for c in conditions if not isinstance(c, str) or not c.strip()]
    if bad:
        raise ValueError(f"conditions must be non-empty strings, got {bad!r}")
    dupes = sorted(c for c, k in Counter(conditions).items() if k > 1)
    if dupes:
        raise ValueError(f"conditions must be distinct; repeated: {', '.join(dupes)}")


def williams_rows(n: int) -> list[list[int]]:
    """Rows of a balanced Latin square over 0..n-1 (n rows for even n, 2n for odd n)."""
    if n < 1:
        raise ValueError(f"need at least one condition, got n={n}")
    # first row 0, 1, n-1, 2, n-2, ...; each further row adds 1 modulo n
    first, low, high = [0], 1, n - 1
    while len(first) < n:
        first.append(low)
        low += 1
        if len(first) < n:
            first.append(high)
            high -= 1
    rows = [[(c + shift) % n for c in first] for shift in range(n)]
    if n % 2 == 1 and n > 1:
        rows += [list(reversed(r)) for r in rows]
    return rows


def condition_orders(conditions: list[str]) -> list[list[str]]:
    """All counterbalanced orders of `conditions`, in a fixed order (index = order_index).

    Two conditions give [[a, b], [b, a]]; n >= 3 give the rows of a Williams design.
    """
    _validate_conditions(conditions)
    return [[conditions[i] for i in row] for row in williams_rows(len(conditions))]


def assign_order_index(existing_active_indices: list[int], n_orders: int) -> int:
    """The order for the next participant: the one least used by active participants.

    `existing_active_indices` are the order indices of participants not withdrawn. Ties go to the
    lowest index, so without withdrawals orders are handed out cyclically (0, 1, 0, 1, ...).
    """
    if not isinstance(n_orders, Integral) or n_orders < 1:
        raise ValueError(f"n_orders must be a positive integer, got {n_orders!r}")
    bad = [i for i in existing_active_indices if not isinstance(i, Integral) or not 0 <= i < n_orders]
    if bad:
        raise ValueError(f"order indices must lie in 0..{n_orders - 1}, got {bad!r}")
    counts = Counter(int(i) for i in existing_active_indices)
    return min(range(n_orders), key=lambda i: (counts[i], i))
