"""End to end: the benchmark's decoded metrics on the tiny synthetic env, PECAN's default against
the paper's losses, and the driving env's measure of its own data."""

from __future__ import annotations

import numpy as np
import pytest

from study.benchmark.runner import Job, run_job
from study.benchmark.synthetic import SyntheticProvider

TINY = SyntheticProvider(n_a=5, n_b=5, length=16)


def test_a_tiny_two_task_set_decodes_above_its_floor_and_stays_in_range() -> None:
    # measured (500 steps, the library default, seeds 0-5 on AMD EPYC): decoded agreement
    # 0.12-0.31 (seed 0: 0.25), out of range 0.04-0.17, encoder monotonicity 0.70-0.81; the
    # random-latent floor (`study.benchmark.heldout.floors`, 10 draws) is agreement 0.046 and
    # monotonicity 0.044. Seeds and CPUs differ widely on 5 + 5 demos, so the bounds are loose:
    # the benchmarks on 20 seeds are the comparison (docs/heldout.md).
    ours = run_job(TINY, Job("pecan", 0, 0), 500)
    assert ours.error is None
    assert ours.metrics["decoded_agreement"] >= 0.08
    assert ours.metrics["monotonicity"] >= 0.4
    assert ours.metrics["decoded_out_of_range"] <= 0.3
    assert ours.metrics["decoded_missing"] == 0.0


def test_the_measure_recovers_each_demo_style_of_the_synthetic_env() -> None:
    data = TINY.load()
    for k in (0, 1):
        got = TINY.measure(data, data.trajectories[data.task_ids == k], k)
        assert np.allclose(got, data.measured[data.task_ids == k], atol=1e-9)


@pytest.mark.slow
def test_the_driving_measure_recovers_the_data_sets_own_styles() -> None:
    from study.benchmark.envs import get_env

    env = get_env("driving")
    data = env.load()
    for k in (0, 1):
        got = env.measure(data, data.trajectories[data.task_ids == k], k)
        assert np.allclose(got, data.measured[data.task_ids == k], atol=1e-9)
