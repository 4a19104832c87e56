"""One PECAN and one SeGMA run through the benchmark runner on every env of issue 15."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from study.benchmark.envs import available_envs, get_env
from study.benchmark.evaluate import DECODED_METRICS, ENCODER_METRICS
from study.benchmark.runner import BenchmarkConfig, run_benchmark

COMMITTED = Path(__file__).resolve().parents[3] / "data" / "platforms_dataset.npz"
ENVS = ["polynomial-4", "polynomial-5", "robot-arm", "reach-3", "reach-2",
        # ~50 s: SeGMA trains its minimum 600 steps on the 730-demo training set whatever max_steps
        pytest.param("polynomial-6", marks=pytest.mark.slow),
        pytest.param("platforms", marks=pytest.mark.skipif(
            not COMMITTED.is_file(), reason="data/platforms_dataset.npz not built"))]


def test_every_env_of_the_paper_is_offered() -> None:
    assert set(available_envs()) == {"driving", "platforms", "polynomial-4", "polynomial-5", "polynomial-6",
                                     "robot-arm", "reach-3", "reach-2"}


def test_an_unknown_env_lists_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="unknown env 'polynomial-7'; valid envs: driving, platforms, "
                                         "polynomial-4, polynomial-5, polynomial-6, reach-2, reach-3, robot-arm"):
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


def test_the_cli_lists_every_env_and_refuses_a_data_file_for_a_computed_one(tmp_path) -> None:
    from typer.testing import CliRunner

    from study.cli import app

    res = CliRunner().invoke(app, ["benchmark", "--env", "mars", "--out", str(tmp_path / "x.csv")])
    assert res.exit_code == 1
    assert ("valid envs: driving, platforms, polynomial-4, polynomial-5, polynomial-6, reach-2, reach-3, robot-arm"
            in res.output)
    data = tmp_path / "d.npz"
    data.write_bytes(b"")
    res = CliRunner().invoke(app, ["benchmark", "--env", "polynomial-4", "--data", str(data), "--runs", "1",
                                   "--methods", "pecan", "--out", str(tmp_path / "p.csv")])
    assert res.exit_code == 1 and "polynomial-4 has no data-set file" in res.output


def test_training_set_sizes_follow_each_envs_extremes() -> None:
    from study.benchmark.runner import _selection_sizes, n_random_per_task

    assert _selection_sizes(get_env("driving")) == (4, 4)
    assert _selection_sizes(get_env("platforms")) == (8, 1)
    assert _selection_sizes(get_env("robot-arm")) == (2, 1)
    assert _selection_sizes(get_env("polynomial-4")) == (16, 25)
    assert _selection_sizes(get_env("reach-3")) == (4, 2)
    assert _selection_sizes(get_env("reach-2")) == (8, 4)
    assert n_random_per_task(None, 3, 8, 1) == 1
    assert n_random_per_task(30, 3, 8, 1) == 2  # 24 corners + 2 random per robot
    with pytest.raises(ValueError, match="24 extremes plus a multiple of 3"):
        n_random_per_task(16, 3, 8, 1)
