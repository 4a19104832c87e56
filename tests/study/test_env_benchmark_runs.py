"""One PECAN and one SeGMA run through the benchmark runner on every env of issue 15."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from study.benchmark.envs import available_envs, get_env
from study.benchmark.evaluate import DECODED_METRICS, ENCODER_METRICS
from study.benchmark.runner import BenchmarkConfig, run_benchmark

COMMITTED = Path(__file__).resolve().parents[2] / "data" / "platforms_dataset.npz"
ENVS = ["polynomial-4", "polynomial-5", "robot-arm",
        # ~50 s: SeGMA trains its minimum 600 steps on the 730-demo training set whatever max_steps
        pytest.param("polynomial-6", marks=pytest.mark.slow),
        pytest.param("platforms", marks=pytest.mark.skipif(
            not COMMITTED.is_file(), reason="data/platforms_dataset.npz not built"))]


def test_every_env_of_the_paper_is_offered() -> None:
    assert set(available_envs()) == {"driving", "platforms", "polynomial-4", "polynomial-5", "polynomial-6",
                                     "robot-arm"}


def test_an_unknown_env_lists_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="unknown env 'polynomial-7'; valid envs: driving, platforms, "
                                         "polynomial-4, polynomial-5, polynomial-6, robot-arm"):
        get_env("polynomial-7")


@pytest.mark.parametrize("env", ENVS)
def test_pecan_and_segma_train_and_score_on_the_env(env, tmp_path) -> None:
    import dataclasses

    provider = get_env(env)
    if env == "platforms":
        provider = dataclasses.replace(provider, path=str(COMMITTED))
    out = tmp_path / f"{env}.csv"
    cfg = BenchmarkConfig(env=env, methods=("pecan", "segma"), runs=1, max_steps=15)
    outcome = run_benchmark(cfg, provider, out)
    assert not outcome.failures, outcome.failures[0].error
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    got = {(r["method"], r["metric"]): float(r["value"]) for r in rows}
    for method in ("pecan", "segma"):
        for metric in ENCODER_METRICS + DECODED_METRICS:  # decoded: the env's measure ran
            assert np.isfinite(got[(method, metric)]), (method, metric)
        assert 1.0 / provider.load().n_tasks - 1e-9 <= got[(method, "task_accuracy")] <= 1.0
