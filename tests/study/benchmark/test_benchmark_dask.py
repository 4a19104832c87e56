"""The benchmark on Dask distributed: a 2-worker LocalCluster gives the pool's rows, a worker that
dies loses only its run (retried once, then reported with its seed), and an unreachable scheduler
fails fast with its address."""

from __future__ import annotations

import csv
import os
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import cloudpickle
import pytest
from typer.testing import CliRunner

from study.benchmark import dask_backend
from study.benchmark.envs import BenchmarkData, Selection
from study.benchmark.evaluate import METRICS
from study.benchmark.runner import BenchmarkConfig, run_benchmark
from study.benchmark.synthetic import SyntheticProvider
from study.cli import app

TINY = SyntheticProvider(n_a=4, n_b=3, length=10)
METHODS = ("segma", "jointvae-low")

# the workers cannot import this test module: ship its classes by value
cloudpickle.register_pickle_by_value(sys.modules[__name__])


def cfg(**kw) -> BenchmarkConfig:
    base = dict(env="synthetic", methods=METHODS, runs=2, max_steps=30)
    base.update(kw)
    return BenchmarkConfig(**base)


def rows(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return sorted(csv.DictReader(fh), key=lambda r: (r["method"], r["run"], r["metric"]))


@dataclass(frozen=True)
class KillingProvider(SyntheticProvider):
    """Kills the Dask worker process running (method, seed) while it selects the training set:
    `once` on the first try only (a marker file in `marker_dir` remembers it), `always` on every
    try. Never kills a process that is not a Dask worker (the test itself)."""

    marker_dir: str = ""
    once: tuple[tuple[str, int], ...] = ()
    always: tuple[tuple[str, int], ...] = ()

    def select(self, data: BenchmarkData, seed: int, n_random_per_task: int, label_mode: str) -> Selection:
        from distributed import get_worker

        key = get_worker().get_current_task()  # ValueError outside a worker: never kills the test
        method = next(m for m in METHODS if f"-{m}-" in key)
        marker = Path(self.marker_dir) / f"{method}-{seed}"
        if (method, seed) in self.always or ((method, seed) in self.once and not marker.exists()):
            marker.touch()
            os._exit(13)
        return super().select(data, seed, n_random_per_task, label_mode)


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster of 2 workers made by the same code as `--scheduler local --jobs 2`."""
    with dask_backend.connect("local", 2) as client:
        yield client.scheduler.address


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> list[dict[str, str]]:
    """The rows of the same benchmark run in this process (the pool's code path with --jobs 1)."""
    out = tmp_path_factory.mktemp("ref") / "ref.csv"
    assert not run_benchmark(cfg(), TINY, out).failures
    return rows(out)


def test_a_two_worker_local_cluster_gives_the_same_rows_as_the_local_pool(tmp_path, cluster, reference) -> None:
    out = tmp_path / "dask.csv"
    outcome = run_benchmark(cfg(), TINY, out, scheduler=cluster)
    assert not outcome.failures and len(outcome.results) == 4
    assert rows(out) == reference
    assert len(reference) == 2 * 2 * len(METRICS)
    import json

    call = json.loads(out.with_suffix(".json").read_text())["wall_seconds_per_call"][-1]
    assert call["scheduler"] == cluster and call["n_trained"] == 4


def test_a_killed_worker_loses_only_its_run_retried_once_then_reported_with_its_seed(
        tmp_path, cluster, reference) -> None:
    out = tmp_path / "kill.csv"
    killer = KillingProvider(4, 3, 10, marker_dir=str(tmp_path), once=(("segma", 0),),
                             always=(("jointvae-low", 1),))
    first = run_benchmark(cfg(), killer, out, scheduler=cluster)
    assert [(r.job.method, r.job.seed) for r in first.failures] == [("jointvae-low", 1)]
    assert "KilledWorker" in first.failures[0].error
    assert (tmp_path / "segma-0").exists()  # segma seed 0 did die once, then ran again
    kept = rows(out)
    assert kept == [r for r in reference if (r["method"], r["run"]) != ("jointvae-low", "1")]
    # the same command again redoes only the failed run, and the file is then complete
    second = run_benchmark(cfg(), TINY, out, scheduler=cluster)
    assert second.skipped == 3 and [(r.job.method, r.job.seed) for r in second.results] == [("jointvae-low", 1)]
    assert rows(out) == reference


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_local_scheduler_gives_each_worker_one_job_at_a_time() -> None:
    """Dask's default saturation (1.1) queues a second task on a 1-thread worker, and a crash of
    that worker is then blamed on the queued job too; the local cluster sets 1.0."""
    with dask_backend.connect("local", 1) as client:
        assert client.cluster.scheduler.WORKER_SATURATION == 1.0
        assert client.cluster.scheduler.allowed_failures == dask_backend.ALLOWED_FAILURES


def test_an_unreachable_scheduler_fails_fast_with_its_address_and_keeps_the_file(tmp_path) -> None:
    address = f"tcp://127.0.0.1:{_closed_port()}"
    out = tmp_path / "kept.csv"
    out.write_text("env,method,run,seed,metric,value\n")
    started = time.perf_counter()
    res = CliRunner().invoke(app, ["benchmark", "--scheduler", address, "--out", str(out), "--force",
                                   "--runs", "1", "--methods", "segma"])
    elapsed = time.perf_counter() - started
    assert res.exit_code == 1
    assert f"Dask scheduler {address} did not answer within 5 s" in res.output
    assert elapsed <= 10.0
    assert out.read_text() == "env,method,run,seed,metric,value\n"  # --force deletes nothing before connecting


@pytest.mark.parametrize("bad", ["foo", "tcp://host", "tcp://host:0", "host:99999"])
def test_a_malformed_scheduler_address_is_named(bad, tmp_path) -> None:
    res = CliRunner().invoke(app, ["benchmark", "--scheduler", bad, "--out", str(tmp_path / "x.csv")])
    assert res.exit_code == 1
    assert f"--scheduler must be 'local' or a Dask scheduler address like tcp://HOST:PORT; got {bad!r}" in res.output
    assert not (tmp_path / "x.csv").exists()


@pytest.mark.slow  # a LocalCluster and a 2-process pool each import torch twice: ~30 s
def test_cli_local_cluster_and_process_pool_write_the_same_rows(tmp_path) -> None:
    common = ["benchmark", "--env", "driving", "--methods", "segma", "--runs", "2", "--max-steps", "30",
              "--jobs", "2"]
    a, b = tmp_path / "pool.csv", tmp_path / "dask.csv"
    assert CliRunner().invoke(app, [*common, "--out", str(a)]).exit_code == 0
    assert CliRunner().invoke(app, [*common, "--out", str(b), "--scheduler", "local"]).exit_code == 0
    assert rows(a) == rows(b) and len(rows(a)) == 2 * len(METRICS)


def test_a_cluster_whose_workers_run_other_code_is_refused_before_anything_runs(
        tmp_path, cluster, monkeypatch) -> None:
    from study.benchmark import store

    monkeypatch.setattr(store, "code_fingerprint", lambda root=None: "this client's other code")
    out = tmp_path / "r.csv"
    with pytest.raises(ValueError, match=r"Dask worker\(s\) tcp://.* run other code than this client"):
        run_benchmark(cfg(), TINY, out, scheduler=cluster)
    assert not out.exists() and not out.with_suffix(".json").exists()


def test_a_server_that_is_not_a_dask_scheduler_is_named(tmp_path) -> None:
    """E.g. the dashboard's port, or a proxy: an HTTP reply is no Dask message."""
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    port = server.getsockname()[1]

    def answer() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            conn.recv(1024)
            conn.sendall(b"HTTP/1.1 400 Bad Request\r\nconnection: close\r\ncontent-length: 0\r\n\r\n")
            conn.close()

    threading.Thread(target=answer, daemon=True).start()
    try:
        with pytest.raises(ConnectionError, match=rf"tcp://127.0.0.1:{port} did not answer as a Dask scheduler"):
            run_benchmark(cfg(), TINY, tmp_path / "r.csv", scheduler=f"tcp://127.0.0.1:{port}", connect_timeout=3)
    finally:
        server.close()
    assert not (tmp_path / "r.csv").exists()
