"""Speed of the preference baseline: select_query and update at 10 answers vs a per-pair/per-sample loop.

Pool: the driving grid of SPEC §4 (16 speeds × 11 gaps = 176 styles, 15,400 pairs), features
min-max normalised to [0, 1]; belief with APReL's defaults (100 samples, burn-in 200, thin 20).
Budgets (issue 7): select_query ≤ 200 ms and update ≤ 200 ms. Prints medians of several runs, the
ratio against the loop reference of tests/aprel_baseline/loop_reference.py, and checks both give the
same answer. Exit status 1 when a budget is exceeded.

    .venv/bin/python benchmarks/speed/bench_aprel.py [--repeats 9] [--loop-repeats 3]
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from aprel_baseline import SamplingBelief, SoftmaxUser, select_query  # noqa: E402

BUDGET_MS = 200.0
N_ANSWERS = 10


def _load_loop_reference():
    spec = importlib.util.spec_from_file_location("aprel_loop_reference", ROOT / "tests/aprel_baseline/loop_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def driving_like_pool() -> np.ndarray:
    speeds, gaps = np.meshgrid(np.linspace(0.0, 1.0, 16), np.linspace(0.0, 1.0, 11), indexing="ij")
    return np.column_stack([speeds.ravel(), gaps.ravel()])


def belief_after(pool: np.ndarray, n_answers: int, seed: int = 0) -> SamplingBelief:
    belief = SamplingBelief(2, rng=np.random.default_rng(seed))
    user = SoftmaxUser([0.8, -0.6], rng=np.random.default_rng(seed + 1))
    asked: list[tuple[int, int]] = []
    for _ in range(n_answers):
        i, j = select_query(belief, pool, exclude=asked)
        asked.append((i, j))
        belief.update(pool[i], pool[j], user.choose(pool[i], pool[j]))
    return belief


def median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=9, help="runs of each vectorised timing")
    parser.add_argument("--loop-repeats", type=int, default=3, help="runs of each loop-reference timing")
    args = parser.parse_args()
    ref = _load_loop_reference()
    pool = driving_like_pool()
    belief = belief_after(pool, N_ANSWERS)
    samples = belief.samples

    ok = True
    print(f"pool {pool.shape[0]} styles ({pool.shape[0] * (pool.shape[0] - 1) // 2} pairs), "
          f"{belief.n_samples} samples, {N_ANSWERS} answers")
    for acquisition in ("mutual_information", "volume_removal"):
        fast = median_ms(lambda: select_query(belief, pool, acquisition), args.repeats)
        slow = median_ms(lambda: ref.loop_select_query(samples, pool, belief.beta, acquisition), args.loop_repeats)
        same = select_query(belief, pool, acquisition) == ref.loop_select_query(samples, pool, belief.beta, acquisition)
        ok &= fast <= BUDGET_MS and same
        print(f"select_query[{acquisition}]: {fast:.1f} ms median (budget {BUDGET_MS:.0f}); "
              f"loop {slow:.0f} ms; ratio {slow / fast:.0f}x; same pair: {same}")

    before = belief_after(pool, N_ANSWERS - 1)
    last = belief.answers[-1]
    copies = [copy.deepcopy(before) for _ in range(args.repeats)]
    fast = median_ms(lambda: copies.pop().update(last.f_a, last.f_b, last.preferred), args.repeats)
    answers = [(a.f_a, a.f_b, a.preferred) for a in belief.answers]

    def loop_update() -> np.ndarray:
        b = copy.deepcopy(before)
        return ref.loop_metropolis_hastings(answers, b.mean, b.n_samples, b.burnin, b.thin, b.proposal_std, b.beta, b.rng)

    slow = median_ms(loop_update, args.loop_repeats)
    same = bool(np.allclose(loop_update(), belief.samples, rtol=1e-9, atol=1e-12))
    ok &= fast <= BUDGET_MS and same
    print(f"update (10th answer, {before.burnin + before.n_samples * before.thin} MH steps): {fast:.1f} ms median "
          f"(budget {BUDGET_MS:.0f}); loop {slow:.0f} ms; ratio {slow / fast:.1f}x; same samples: {same}")
    print("OK" if ok else "FAILED: over budget or different from the loop reference")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
