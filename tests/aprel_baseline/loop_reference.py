"""Straightforward per-pair, per-sample, per-answer loop implementations of the aprel_baseline formulas.

The reference the vectorised package is checked against (tests) and timed against
(benchmarks/speed/bench_aprel.py). Plain Python floats and `math`, written from SPEC §5 directly.
"""

from __future__ import annotations

import math

import numpy as np


def _dot(u, v) -> float:
    return sum(float(a) * float(b) for a, b in zip(u, v))


def _softmax_first(w, f_a, f_b, beta: float) -> float:
    """exp(βR_A) / (exp(βR_A) + exp(βR_B)), written to avoid overflow."""
    z = beta * (_dot(w, f_a) - _dot(w, f_b))
    if z >= 0:
        return 1.0 / (1.0 + math.exp(-z))
    e = math.exp(z)
    return e / (1.0 + e)


def _pairs(n: int):
    for i in range(n):
        for j in range(i + 1, n):
            yield i, j


def loop_mutual_information(samples, pool, beta: float) -> list[float]:
    """(1/M) Σ_m Σ_q p_m(q) log2(M p_m(q) / Σ_m' p_m'(q)) for every pair i < j, with 0·log 0 = 0."""
    m_count = len(samples)
    values = []
    for i, j in _pairs(len(pool)):
        probs = []
        for w in samples:
            p = _softmax_first(w, pool[i], pool[j], beta)
            probs.append((p, 1.0 - p))
        total = 0.0
        for q in (0, 1):
            column_sum = sum(p[q] for p in probs)
            for p in probs:
                if p[q] > 0.0:
                    total += p[q] * math.log2(m_count * p[q] / column_sum)
        values.append(total / m_count)
    return values


def loop_volume_removal(samples, pool, beta: float) -> list[float]:
    """1 − Σ_q p̄(q)² for every pair i < j."""
    values = []
    for i, j in _pairs(len(pool)):
        p_bar = sum(_softmax_first(w, pool[i], pool[j], beta) for w in samples) / len(samples)
        values.append(1.0 - (p_bar**2 + (1.0 - p_bar) ** 2))
    return values


def loop_select_query(samples, pool, beta: float, acquisition: str) -> tuple[int, int]:
    """The first pair of distinct rows with the largest score."""
    score_fn = {"mutual_information": loop_mutual_information, "volume_removal": loop_volume_removal}[acquisition]
    best, best_pair = -math.inf, None
    for (i, j), s in zip(_pairs(len(pool)), score_fn(samples, pool, beta)):
        if any(a != b for a, b in zip(pool[i], pool[j])) and s > best:
            best, best_pair = s, (i, j)
    return best_pair


def loop_log_likelihood(w, answers, beta: float) -> float:
    """Σ over answers of log P(answer | w), one answer at a time."""
    total = 0.0
    for f_a, f_b, preferred in answers:
        p = _softmax_first(w, f_a, f_b, beta)
        total += math.log(p if preferred == 0 else 1.0 - p)
    return total


def loop_metropolis_hastings(answers, start, n_samples, burnin, thin, proposal_std, beta, rng):
    """The belief's chain with a loop over answers, drawing from `rng` in the same order as the package."""
    dim = len(start)
    n_steps = burnin + n_samples * thin
    noise = rng.normal(0.0, proposal_std, size=(n_steps, dim))
    uniforms = rng.random(n_steps)
    current = [float(x) for x in start]
    current_ll = loop_log_likelihood(current, answers, beta)
    kept = []
    for t in range(n_steps):
        proposal = [current[d] + float(noise[t][d]) for d in range(dim)]
        norm = math.sqrt(sum(x * x for x in proposal))
        if norm > 0.0:
            proposal = [x / norm for x in proposal]
            proposal_ll = loop_log_likelihood(proposal, answers, beta)
            if math.log(uniforms[t]) < proposal_ll - current_ll:
                current, current_ll = proposal, proposal_ll
        if t >= burnin and (t - burnin + 1) % thin == 0:
            kept.append(list(current))
    return np.array(kept)
