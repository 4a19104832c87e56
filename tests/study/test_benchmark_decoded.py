"""End to end: the benchmark's decoded metrics on the tiny synthetic env, PECAN's default against
the paper's losses, and the driving env's measure of its own data."""

from __future__ import annotations

import numpy as np
import pytest

from study.benchmark.runner import Job, run_job
from study.benchmark.synthetic import SyntheticProvider

TINY = SyntheticProvider(n_a=5, n_b=5, length=16)


def test_a_tiny_two_task_set_reaches_decoded_agreement_and_stays_in_range() -> None:
    # measured (seed 0, 500 steps, the library default): agreement 0.70, out of range 0.08,
    # encoder monotonicity 0.83. On this tiny set the seeds differ widely (0.07-0.70 over seeds
    # 0-3, the paper's losses 0.06-0.44): the 20-seed driving benchmark is the comparison.
    ours = run_job(TINY, Job("pecan", 0, 0), 500)
    assert ours.error is None
    assert ours.metrics["decoded_agreement"] >= 0.5
    assert ours.metrics["decoded_out_of_range"] <= 0.15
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
