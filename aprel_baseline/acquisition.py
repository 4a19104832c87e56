"""Query selection over every pair of a discrete pool, and the behaviour to show for a belief.

For a pair (i, j) and posterior samples w_1..w_M, p_m(q) is the softmax probability that the user
answers q ∈ {i, j} if w_m were true, and p̄(q) = (1/M) Σ_m p_m(q). Scores (vectorised over pairs and
samples, in blocks of pairs that stay in cache):

- mutual information (SPEC §5): (1/M) Σ_m Σ_q p_m(q) log2(M p_m(q) / Σ_m' p_m'(q))
  = H(p̄) − (1/M) Σ_m H(p_m), with 0·log 0 = 0, so it stays finite when probabilities are 0 or 1;
- volume removal: 1 − Σ_q p̄(q)², the expected volume *removed* (maximised);
- random: a uniformly random admissible pair.

Pairs of identical feature rows, and pairs listed in `exclude`, are never chosen.

Speed: `query_scores` runs the same element-wise operations, in the same order, on blocks of
pairs into buffers allocated once per call (`_ScoreBuffers`), so every score is bit-identical to
the allocating functions `mutual_information` / `volume_removal` (tests compare them with
`np.array_equal`) while no block allocates (fresh arrays of this size cost page faults, about
two thirds of the time). Blocks of 256 pairs keep the buffers (~200 kB each at 100 samples)
in the core's cache.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
from scipy.special import entr, expit

from aprel_baseline._checks import as_pool, make_rng
from aprel_baseline.belief import SamplingBelief

ACQUISITIONS = ("mutual_information", "volume_removal", "random")
_BLOCK_PAIRS = 256  # pairs scored per vectorised block (256 x 100 samples: ~0.2 MB per buffer)
# Scores (and rewards) this close to the best, relative to max(1, |best|), count as a tie. Pairs that
# are mirror images in a symmetric pool score the same up to the last bits, and those bits depend on
# the CPU's BLAS kernel (OPENBLAS_CORETYPE, the CPU model): without a tolerance the "first" of two
# tied pairs is a coin the CPU tosses. 1e-9 is far above rounding (~1e-15) and far below any score
# difference that means something (mutual information is in bits, at most 1).
TIE_TOLERANCE = 1e-9


def first_best(values: np.ndarray) -> int:
    """Index of the first entry within `TIE_TOLERANCE` (relative to max(1, |max|)) of the largest
    finite entry: argmax with ties decided by position, not by rounding. -inf entries (masked) are
    never chosen unless every entry is -inf (then 0, as `np.argmax`)."""
    values = np.asarray(values, dtype=float)
    top = float(np.max(values))
    if not np.isfinite(top):
        return int(np.argmax(values))
    return int(np.argmax(values >= top - TIE_TOLERANCE * max(1.0, abs(top))))


def all_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays (I, J) of every unordered pair i < j of n items, in row-major order."""
    return np.triu_indices(n, k=1)


def pair_logits(rewards: np.ndarray, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """(len(first), M) logits β(R_first − R_second) of choosing the first; `rewards` is β·(pool @ samples.T)."""
    x = np.take(rewards, first, axis=0)
    x -= np.take(rewards, second, axis=0)
    return x


def _probability_and_entropy(logits: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Elementwise p = σ(x) and the binary entropy H(p) in nats, finite for any finite x.

    With a = |x| and e = exp(−a): σ(−a) = e / (1 + e) and H = log1p(e) + a·σ(−a), which is 0, not
    NaN, when p rounds to 0 or 1 (the 0·log 0 of APReL).
    """
    a = np.abs(logits)
    e = np.exp(-a)
    small = e / (1.0 + e)  # σ(−|x|), the less likely answer
    entropy = np.log1p(e)
    entropy += a * small
    np.subtract(1.0, small, out=small, where=logits >= 0)  # now σ(x)
    return small, entropy


def _binary_entropy_bits(p: np.ndarray) -> np.ndarray:
    return (entr(p) + entr(1.0 - p)) / np.log(2.0)


def mutual_information(logits: np.ndarray) -> np.ndarray:
    """Mutual information (bits) per row of (n_pairs, M) logits: H(p̄) − (1/M) Σ_m H(p_m)."""
    p, entropy = _probability_and_entropy(logits)
    return _binary_entropy_bits(p.mean(axis=1)) - entropy.mean(axis=1) / np.log(2.0)


def volume_removal(logits: np.ndarray) -> np.ndarray:
    """Expected volume removed, 1 − Σ_q p̄(q)², per row of (n_pairs, M) logits."""
    p_bar = expit(logits).mean(axis=1)
    return 1.0 - (p_bar**2 + (1.0 - p_bar) ** 2)


_SCORES = {"mutual_information": mutual_information, "volume_removal": volume_removal}


def admissible_pairs(pool: np.ndarray, exclude: Iterable[tuple[int, int]] | None = None) -> np.ndarray:
    """Boolean mask over `all_pairs(n)`: the two rows differ and the pair is not in `exclude`."""
    n = pool.shape[0]
    _, label = np.unique(pool, axis=0, return_inverse=True)
    label = label.reshape(-1)
    if label.max() < 1:
        raise ValueError("the pool needs at least 2 distinct trajectories (feature rows) to form a query")
    first, second = all_pairs(n)
    mask = label[first] != label[second]
    for pair in exclude or ():
        i, j = _pair_indices(pair, n)
        lo, hi = min(i, j), max(i, j)
        # position of (lo, hi) in the row-major upper triangle
        mask[lo * n - lo * (lo + 1) // 2 + (hi - lo - 1)] = False
    if not mask.any():
        raise ValueError("every pair of distinct trajectories in the pool is excluded")
    return mask


def _pair_indices(pair: Any, n: int) -> tuple[int, int]:
    try:
        i, j = (int(v) for v in pair)
    except (TypeError, ValueError):
        raise ValueError(f"exclude must hold (i, j) index pairs, got {pair!r}") from None
    if not (0 <= i < n and 0 <= j < n) or i == j:
        raise ValueError(f"excluded pair {pair!r} is not a pair of distinct indices in a pool of {n}")
    return i, j


class _ScoreBuffers:
    """Work arrays for scoring blocks of up to `rows` pairs against `m` samples, reused per block.

    Each method performs exactly the operations of its allocating counterpart above (same ufuncs,
    same operands, same order), writing into these buffers, so the results are bit-identical.
    """

    def __init__(self, rows: int, m: int) -> None:
        self.x = np.empty((rows, m))  # logits
        self.y = np.empty((rows, m))
        self.a = np.empty((rows, m))
        self.e = np.empty((rows, m))
        self.ge = np.empty((rows, m), dtype=bool)

    def logits(self, rewards: np.ndarray, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        """`pair_logits(rewards, first, second)` into the buffer."""
        k = first.size
        x, y = self.x[:k], self.y[:k]
        np.take(rewards, first, axis=0, out=x)
        np.take(rewards, second, axis=0, out=y)
        np.subtract(x, y, out=x)
        return x

    def mutual_information(self, logits: np.ndarray) -> np.ndarray:
        """`mutual_information(logits)` (see `_probability_and_entropy`), into the buffers."""
        k = logits.shape[0]
        a, e, small, entropy, ge = self.a[:k], self.e[:k], self.y[:k], self.x[:k], self.ge[:k]
        np.abs(logits, out=a)
        np.negative(a, out=e)
        np.exp(e, out=e)  # e = exp(-|x|)
        np.add(1.0, e, out=small)
        np.divide(e, small, out=small)  # σ(−|x|)
        np.greater_equal(logits, 0, out=ge)  # before `entropy` overwrites the logits
        np.log1p(e, out=entropy)
        np.multiply(a, small, out=e)
        np.add(entropy, e, out=entropy)
        np.subtract(1.0, small, out=small, where=ge)  # now σ(x)
        return _binary_entropy_bits(small.mean(axis=1)) - entropy.mean(axis=1) / np.log(2.0)

    def volume_removal(self, logits: np.ndarray) -> np.ndarray:
        """`volume_removal(logits)`, into the buffers."""
        k = logits.shape[0]
        p = self.a[:k]
        expit(logits, out=p)
        p_bar = p.mean(axis=1)
        return 1.0 - (p_bar**2 + (1.0 - p_bar) ** 2)


def query_scores(belief: SamplingBelief, pool_features: Any, acquisition: str = "mutual_information") -> np.ndarray:
    """The acquisition value of every pair in `all_pairs(n)` (no masking); bit-identical to
    `mutual_information` / `volume_removal` applied to `pair_logits` of every pair."""
    if acquisition not in _SCORES:
        raise ValueError(f"unknown acquisition {acquisition!r}; choose one of {', '.join(_SCORES)}")
    pool = as_pool(pool_features, belief.dim)
    rewards = belief.beta * (pool @ belief.samples.T)  # (n, M)
    first, second = all_pairs(pool.shape[0])
    scores = np.empty(first.size)
    buffers = _ScoreBuffers(min(_BLOCK_PAIRS, first.size), rewards.shape[1])
    score = getattr(buffers, acquisition)
    for start in range(0, first.size, _BLOCK_PAIRS):  # blocks keep the buffers in cache
        block = slice(start, start + _BLOCK_PAIRS)
        scores[block] = score(buffers.logits(rewards, first[block], second[block]))
    return scores


def select_query(
    belief: SamplingBelief,
    pool_features: Any,
    acquisition: str = "mutual_information",
    exclude: Iterable[tuple[int, int]] | None = None,
    rng: Any = None,
) -> tuple[int, int]:
    """The pair (i, j), i < j, of pool rows maximising the acquisition; ties (within
    `TIE_TOLERANCE`) go to the first pair, so the choice does not depend on the CPU's rounding.

    `exclude` lists (i, j) pairs (either order) not to ask again. "random" draws from `rng`
    (default: the belief's rng); the other acquisitions use no randomness.
    """
    if acquisition not in ACQUISITIONS:
        raise ValueError(f"unknown acquisition {acquisition!r}; choose one of {', '.join(ACQUISITIONS)}")
    pool = as_pool(pool_features, belief.dim)
    mask = admissible_pairs(pool, exclude)
    first, second = all_pairs(pool.shape[0])
    if acquisition == "random":
        generator = belief.rng if rng is None else make_rng(rng)
        k = int(generator.choice(np.flatnonzero(mask)))
    else:
        scores = np.where(mask, query_scores(belief, pool, acquisition), -np.inf)
        k = first_best(scores)
    return int(first[k]), int(second[k])


def best_trajectory(belief: SamplingBelief, pool_features: Any) -> int:
    """Index of the pool row with the highest estimated reward mean·φ (ties within
    `TIE_TOLERANCE`: the first)."""
    pool = as_pool(pool_features, belief.dim)
    return first_best(pool @ belief.mean)
