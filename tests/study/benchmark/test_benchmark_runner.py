"""The benchmark runner end to end on a tiny injected synthetic environment."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from study.benchmark.envs import BenchmarkData, Selection
from study.benchmark.evaluate import METRICS
from study.benchmark.runner import BenchmarkConfig, n_random_per_task, plan, run_benchmark
from study.benchmark.synthetic import SyntheticProvider

TINY = SyntheticProvider(n_a=4, n_b=3, length=10)
METHODS = ("segma", "jointvae-low")


def cfg(**kw) -> BenchmarkConfig:
    base = dict(env="synthetic", methods=METHODS, runs=2, max_steps=60)
    base.update(kw)
    return BenchmarkConfig(**base)


def rows(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


@dataclass(frozen=True)
class FlakyProvider(SyntheticProvider):
    """Raises while selecting the training set for the seeds in `fail_seeds`."""

    fail_seeds: tuple[int, ...] = ()

    def select(self, data: BenchmarkData, seed: int, n_random_per_task: int, label_mode: str) -> Selection:
        if seed in self.fail_seeds:
            raise RuntimeError(f"simulated crash for seed {seed}")
        return super().select(data, seed, n_random_per_task, label_mode)


def test_two_methods_two_runs_write_long_format_rows_and_a_sidecar(tmp_path) -> None:
    out = tmp_path / "r.csv"
    outcome = run_benchmark(cfg(), TINY, out)
    assert not outcome.failures and len(outcome.results) == 4
    table = rows(out)
    assert list(table[0]) == ["env", "profile", "method", "run", "seed", "metric", "value"]
    assert {r["profile"] for r in table} == {"ours"}
    assert len(table) == 2 * 2 * len(METRICS)
    assert {(r["method"], r["run"], r["seed"]) for r in table} == {
        (m, str(r), str(r)) for m in METHODS for r in (0, 1)
    }
    acc = [float(r["value"]) for r in table if r["metric"] == "task_accuracy"]
    assert all(0.5 <= a <= 1.0 for a in acc)
    side = json.loads(out.with_suffix(".json").read_text())
    assert side["config"]["methods"] == list(METHODS)
    assert len(side["timings"]) == 4 and "torch" in side["versions"]
    # the CPU model and BLAS kernel choice, since last bits may differ between them
    assert side["versions"]["cpu"] and side["versions"]["cpu"] != "unknown" and "openblas_coretype" in side["versions"]
    # each job's CPU seconds (training + scoring in its worker) beside its wall seconds
    assert all(0 < t["cpu_seconds"] < 10 * (t["train_seconds"] + t["eval_seconds"]) + 5 for t in side["timings"])


def test_out_in_a_folder_that_does_not_exist_yet_is_created(tmp_path) -> None:
    out = tmp_path / "new" / "deeper" / "r.csv"
    outcome = run_benchmark(cfg(runs=1, methods=("segma",)), TINY, out)
    assert not outcome.failures and out.exists() and out.with_suffix(".json").exists()


def test_same_arguments_give_the_same_numbers(tmp_path) -> None:
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    run_benchmark(cfg(runs=1), TINY, a)
    run_benchmark(cfg(runs=1), TINY, b)
    assert a.read_text() == b.read_text()


def test_a_crashed_run_is_reported_with_its_seed_and_a_rerun_completes_only_it(tmp_path) -> None:
    out = tmp_path / "r.csv"
    first = run_benchmark(cfg(), FlakyProvider(4, 3, 10, fail_seeds=(1,)), out)
    assert {(r.job.method, r.job.seed) for r in first.failures} == {(m, 1) for m in METHODS}
    assert "seed 1" in first.failures[0].error
    kept = rows(out)
    assert {r["run"] for r in kept} == {"0"} and len(kept) == 2 * len(METRICS)
    side = json.loads(out.with_suffix(".json").read_text())
    assert {f["seed"] for f in side["failures"]} == {1}

    second = run_benchmark(cfg(), FlakyProvider(4, 3, 10), out)
    assert second.skipped == 2 and {r.job.run for r in second.results} == {1}
    assert not second.failures
    table = rows(out)
    assert table[: len(kept)] == kept  # finished rows untouched
    assert len(table) == 2 * 2 * len(METRICS)
    third = run_benchmark(cfg(), TINY, out)
    assert third.skipped == 4 and third.results == []


def test_other_arguments_on_an_existing_file_are_refused_unless_forced(tmp_path) -> None:
    out = tmp_path / "r.csv"
    run_benchmark(cfg(runs=1), TINY, out)
    with pytest.raises(ValueError, match=r"other arguments \(runs: 1 -> 2\).*--force"):
        run_benchmark(cfg(runs=2), TINY, out)
    out.with_suffix(".json").unlink()
    with pytest.raises(ValueError, match="without its sidecar"):
        run_benchmark(cfg(runs=1), TINY, out)
    redone = run_benchmark(cfg(runs=2), TINY, out, force=True)
    assert len(redone.results) == 4 and len(rows(out)) == 4 * len(METRICS)


def test_a_file_made_by_other_code_is_not_resumed(tmp_path, monkeypatch) -> None:
    from study.benchmark import store

    out = tmp_path / "r.csv"
    run_benchmark(cfg(runs=1), TINY, out)
    assert run_benchmark(cfg(runs=1), TINY, out).skipped == 2  # same code: resumed
    monkeypatch.setattr(store, "code_fingerprint", lambda root=None: "changed")
    with pytest.raises(ValueError, match=r"r.csv was made by other code .*pecan.*--force"):
        run_benchmark(cfg(runs=1), TINY, out)
    side = json.loads(out.with_suffix(".json").read_text())
    del side["versions"]["code_fingerprint"]
    out.with_suffix(".json").write_text(json.dumps(side))
    with pytest.raises(ValueError, match="records no code fingerprint"):
        run_benchmark(cfg(runs=1), TINY, out)


def test_code_fingerprint_follows_the_method_sources(tmp_path) -> None:
    from study.benchmark.store import code_fingerprint

    (tmp_path / "pecan").mkdir()
    (tmp_path / "pecan" / "a.py").write_text("x = 1\n")
    first = code_fingerprint(tmp_path)
    (tmp_path / "docs.md").write_text("not code")
    assert code_fingerprint(tmp_path) == first
    (tmp_path / "pecan" / "a.py").write_text("x = 2\n")
    assert code_fingerprint(tmp_path) != first
    second = code_fingerprint(tmp_path)
    (tmp_path / "study" / "benchmark").mkdir(parents=True)
    (tmp_path / "study" / "benchmark" / "claims.py").write_text("judges files, computes no row\n")
    assert code_fingerprint(tmp_path) == second
    (tmp_path / "study" / "benchmark" / "evaluate.py").write_text("computes rows\n")
    assert code_fingerprint(tmp_path) != second


def test_sweeps_add_their_columns_and_validate_sizes(tmp_path) -> None:
    out = tmp_path / "sweep.csv"
    run_benchmark(cfg(methods=("segma",), runs=1, style_dims=(1, 3), n_demos=(10,)), TINY, out)
    table = rows(out)
    assert list(table[0])[5:7] == ["style_dim", "n_demos"]
    assert {r["style_dim"] for r in table} == {"1", "3"} and {r["n_demos"] for r in table} == {"10"}
    assert n_random_per_task(16, 2) == 4 and n_random_per_task(64, 2) == 28
    with pytest.raises(ValueError, match="8 extremes plus a multiple of 2"):
        n_random_per_task(17, 2)
    assert len(plan(cfg(runs=3, style_dims=(1, 2, 3)))) == 3 * 3 * 2


def test_unknown_methods_list_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="unknown method 'pecan2'; valid methods: pecan, pecan-paper, pecan-no-corners, pecan-measured, ours-l, ours-x, segma"):
        cfg(methods=("pecan2",)).validate()


@pytest.mark.slow  # two spawned workers import torch: ~15 s on a loaded machine
def test_parallel_workers_give_the_same_numbers_as_one_process(tmp_path) -> None:
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    run_benchmark(cfg(), TINY, a, jobs=1)
    run_benchmark(cfg(), TINY, b, jobs=2)
    key = lambda r: (r["method"], r["run"], r["metric"])  # noqa: E731
    assert sorted(rows(a), key=key) == sorted(rows(b), key=key)


def test_paper_profile_rows_carry_their_profile_and_a_file_is_resumed_only_under_it(tmp_path) -> None:
    out = tmp_path / "paper.csv"
    outcome = run_benchmark(cfg(runs=1, methods=("pecan", "segma"), max_steps=3, profile="paper"), TINY, out)
    assert not outcome.failures
    table = rows(out)
    assert {r["profile"] for r in table} == {"paper"} and {r["method"] for r in table} == {"pecan", "segma"}
    side = json.loads(out.with_suffix(".json").read_text())
    assert side["config"]["profile"] == "paper"
    again = run_benchmark(cfg(runs=1, methods=("pecan", "segma"), max_steps=3, profile="paper"), TINY, out)
    assert again.skipped == 2 and not again.results
    with pytest.raises(ValueError, match="profile: 'paper' -> 'ours'"):
        run_benchmark(cfg(runs=1, methods=("pecan", "segma"), max_steps=3), TINY, out)


def test_the_paper_profile_trains_pecan_with_the_reference_preset() -> None:
    from pecan.methods import get_method
    from study.benchmark.runner import Job, run_job

    data = TINY.load()
    sel = TINY.select(data, 0, 1, "extremes")
    model = get_method("pecan", "paper")(data.trajectories[sel.indices], sel.labels, data.n_tasks, data.style_dim,
                                         seed=0, max_steps=2)
    assert model.config.loop == "reference" and model.config.representation == "actions"
    assert get_method("pecan")(data.trajectories[sel.indices], sel.labels, data.n_tasks, data.style_dim,
                               seed=0, max_steps=2).config.loop == "ours"
    with pytest.raises(ValueError, match=r"unknown method 'pecan-paper'.*\(profile paper\)"):
        get_method("pecan-paper", "paper")
    res = run_job(TINY, Job("ours-l", 0, 0, profile="paper"), max_steps=2)
    assert res.error is None and 0 <= res.metrics["monotonicity"] <= 1


def test_old_files_are_read_with_todays_names_and_profile(tmp_path) -> None:
    from study.benchmark.store import read_rows
    from study.benchmark.summary import load_results

    old = tmp_path / "old.csv"
    old.write_text("env,method,run,seed,metric,value\n"
                   "driving,pecan,0,0,monotonicity,0.8\n"
                   "driving,pecan,0,0,monotonicity_raw,0.6\n"
                   "driving,pecan,0,0,task_accuracy,1.0\n")
    df = load_results(old)
    got = dict(zip(df["metric"], df["value"]))
    assert got == {"monotonicity_scaled": 0.8, "monotonicity": 0.6, "task_accuracy": 1.0}
    assert set(df["profile"]) == {"ours"}
    assert {r["metric"]: r["value"] for r in read_rows(old)} == {
        "monotonicity_scaled": "0.8", "monotonicity": "0.6", "task_accuracy": "1.0"}
    new = tmp_path / "new.csv"  # a file in today's names is read as it is
    new.write_text("env,profile,method,run,seed,metric,value\n"
                   "driving,paper,pecan,0,0,monotonicity,0.6\n"
                   "driving,paper,pecan,0,0,monotonicity_scaled,0.8\n")
    df = load_results(new)
    assert dict(zip(df["metric"], df["value"])) == {"monotonicity": 0.6, "monotonicity_scaled": 0.8}
    assert set(df["profile"]) == {"paper"}
