"""Overhead of running benchmark jobs on Dask distributed (`pecan-study benchmark --scheduler`).

On a LocalCluster of 2 worker processes (1 thread each, the `--scheduler local --jobs 2` set-up;
or an existing cluster with --scheduler ADDRESS) it measures:

1. Per-run scheduling overhead (issue 20 goal: <= 0.5 s): a no-op job that returns a result the size
   of a real one (a `JobResult` with every metric), submitted one at a time: submit -> the worker
   starts it, the worker's end -> the result in the client, and the whole round trip. Same host,
   so the worker's and the client's clocks agree.
2. The same no-op jobs through the runner's own hand-out loop (`dask_backend.run_jobs`'s one job
   per worker thread), pipelined: wall time x workers / jobs = what each run costs a worker.
3. Sharing the data set: registering the client's driving data as the `SharedData` worker plugin
   (what the runner does) against each worker loading the cached file itself
   (`DrivingProvider().load()`), and the pickled size.

    .venv/bin/python benchmarks/speed/bench_dask.py [--jobs 200] [--scheduler tcp://HOST:PORT]

The machine is shared: the load average is printed alongside; report medians.
"""

from __future__ import annotations

import argparse
import os
import pickle
import statistics
import time

from study.benchmark import dask_backend
from study.benchmark.evaluate import METRICS
from study.benchmark.runner import Job, JobResult


def noop_job(job: Job, data_plugin: str | None) -> tuple[JobResult, str, float, float]:
    """What `run_on_worker` does around a run, without the run: look up the shared data, build a
    result with every metric; returns it with the start and end wall clocks."""
    started = time.time()
    if data_plugin is not None:
        from distributed import get_worker

        get_worker().plugins[data_plugin].data  # noqa: B018  (the lookup a real job makes)
    res = JobResult(job, metrics={m: 0.5 for m in METRICS}, train_seconds=1.0, eval_seconds=0.1)
    return res, "fingerprint", started, time.time()


def pct(values: list[float], q: float) -> float:
    return statistics.quantiles(values, n=100)[int(q) - 1] if len(values) > 1 else values[0]


def latency(client, n: int, plugin: str) -> None:
    to_start, back, total = [], [], []
    for i in range(n):
        t0 = time.time()
        fut = client.submit(noop_job, Job("pecan", i, i), plugin, pure=False)
        _, _, started, ended = fut.result()
        t3 = time.time()
        to_start.append(started - t0)
        back.append(t3 - ended)
        total.append(t3 - t0)
        fut.release()
    print(f"1. one at a time, {n} no-op jobs: submit -> start median {statistics.median(to_start) * 1e3:.1f} ms "
          f"(p95 {pct(to_start, 95) * 1e3:.1f}); end -> result in client median "
          f"{statistics.median(back) * 1e3:.1f} ms (p95 {pct(back, 95) * 1e3:.1f}); round trip median "
          f"{statistics.median(total) * 1e3:.1f} ms (p95 {pct(total, 95) * 1e3:.1f}, max {max(total) * 1e3:.1f})")


def pipelined(client, n: int, plugin: str) -> None:
    from distributed import as_completed

    workers = dask_backend.worker_slots(client)
    waiting = [Job("pecan", i, i) for i in range(n)][::-1]
    running = as_completed()
    live: set = set()

    def submit_more() -> None:  # the same rule as dask_backend.run_jobs: one job per thread
        for _ in range(dask_backend.worker_slots(client) - len(live)):
            if waiting:
                fut = client.submit(noop_job, waiting.pop(), plugin, pure=False)
                live.add(fut)
                running.add(fut)

    t0 = time.perf_counter()
    submit_more()
    for fut in running:
        live.discard(fut)
        fut.result()
        fut.release()
        submit_more()
    wall = time.perf_counter() - t0
    print(f"2. pipelined, {n} no-op jobs on {workers} worker threads (one per thread at a time): "
          f"{wall:.2f} s wall = {wall * workers / n * 1e3:.1f} ms of each worker per run")


def data_sharing(client) -> None:
    from study.benchmark.envs import DrivingProvider

    data = DrivingProvider().load()
    size = len(pickle.dumps(data, protocol=5))
    t0 = time.perf_counter()
    name = dask_backend.share_data(client, data)
    client.run(lambda dask_worker: dask_worker.plugins[name].data.n_tasks)  # every worker has it
    shared = time.perf_counter() - t0
    client.unregister_worker_plugin(name)

    def load_here() -> float:
        from study.benchmark.envs import DrivingProvider as P

        started = time.perf_counter()
        P().load()
        return time.perf_counter() - started

    loads = client.run(load_here)
    print(f"3. data set ({size / 1e6:.2f} MB pickled): worker plugin to all {len(loads)} workers "
          f"{shared * 1e3:.0f} ms in all; each worker loading the cached file itself "
          f"{', '.join(f'{v * 1e3:.0f}' for v in loads.values())} ms (working directory "
          f"{os.getcwd()}: the file must exist on every worker's machine)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=200, help="no-op jobs for the pipelined figure")
    parser.add_argument("--latency-jobs", type=int, default=50, help="no-op jobs submitted one at a time")
    parser.add_argument("--scheduler", default="local", help="'local' (2 workers) or tcp://HOST:PORT")
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}; {os.cpu_count()} cores")
    t0 = time.perf_counter()
    with dask_backend.connect(args.scheduler, 2) as client:
        print(f"cluster up in {time.perf_counter() - t0:.2f} s ({args.scheduler})")
        from study.benchmark.envs import DrivingProvider

        plugin = dask_backend.share_data(client, DrivingProvider().load())
        client.submit(noop_job, Job("pecan", 0, 0), plugin, pure=False).result()  # warm up
        latency(client, args.latency_jobs, plugin)
        pipelined(client, args.jobs, plugin)
        client.unregister_worker_plugin(plugin)
        data_sharing(client)
        t0 = time.perf_counter()
    print(f"cluster closed in {time.perf_counter() - t0:.2f} s")


if __name__ == "__main__":
    main()
