"""Run benchmark jobs on a Dask distributed cluster (`pecan-study benchmark --scheduler ...`).

`connect("local", n)` starts a `LocalCluster` of n worker processes (one thread each, so one job
per process, and torch is set to one thread in every job); `connect("tcp://HOST:PORT")` joins a
running cluster (a `dask scheduler` with its workers, dask-jobqueue on Slurm, dask-kubernetes).
`run_jobs` sends one task per (method, run, sweep setting) job and yields each `JobResult` as it
finishes, so the runner appends its rows at once, exactly as with the process pool.

Faults: a task is submitted with `retries=1` (an exception escaping `run_job`, which catches its own,
is retried once) and the local cluster's scheduler has `allowed_failures=1`: a job whose worker
process dies is rerun once on another (or the restarted) worker; a second death gives Dask's
`KilledWorker`, reported as that job's failure with its seed, and the other jobs go on. A remote
scheduler applies its own `distributed.scheduler.allowed-failures` (Dask's default is 3).

Only as many jobs as the cluster has worker threads are on it at a time (more are handed out as
threads free up), and the local scheduler gives each worker one task at a time
(worker-saturation 1.0): Dask counts a worker's death against every task queued on that worker,
so a queue would let one crashing run use up its neighbours' retry.

Data: the client builds the data set once (`provider.load()`, from its cached file) and registers
it as a worker plugin (`SharedData`); the scheduler keeps it and gives it to every worker that
connects, also those that join later or restart after a crash, so a worker never needs the data
file. (Scattering it instead lost it when the workers holding it died; `benchmarks/speed/bench_dask.py`
measures the plugin against each worker loading the cached file itself.)

Code: each task returns its worker's code fingerprint (`store.code_fingerprint`); a row computed by
other code than the client's is refused (the job is reported failed), so the fingerprint in the
sidecar stays true on a cluster of other machines.
"""

from __future__ import annotations

import functools
import uuid
import warnings
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, Iterator

from distributed import WorkerPlugin

from study.benchmark import store
from study.benchmark.envs import BenchmarkData, EnvProvider
from study.benchmark.runner import Job, JobResult, init_worker, run_job

if TYPE_CHECKING:
    from distributed import Client

CONNECT_TIMEOUT_S = 5.0  # an address that does not answer fails after this (issue 20: <= 10 s)
ALLOWED_FAILURES = 1  # worker deaths a job survives on the local cluster (then KilledWorker)
TASK_RETRIES = 1  # reruns of a task whose function raised (run_job catches its own errors)


def check_address(scheduler: str) -> str:
    """`scheduler` if it is "local" or looks like a scheduler address (PROTOCOL://HOST:PORT or
    HOST:PORT); ValueError naming the expected forms otherwise."""
    text = scheduler.strip()
    if text == "local":
        return text
    rest = text.split("://", 1)[1] if "://" in text else text
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(
            f"--scheduler must be 'local' or a Dask scheduler address like tcp://HOST:PORT; got {scheduler!r}"
        )
    return text


@functools.cache
def _worker_fingerprint() -> str:
    return store.code_fingerprint()


class SharedData(WorkerPlugin):
    """A Dask worker plugin carrying the client's data set: the scheduler keeps it and hands it to
    every worker that connects, also one restarted after a crash, so the data outlive any worker."""

    def __init__(self, data: BenchmarkData) -> None:
        self.data = data


def run_on_worker(provider: EnvProvider, job: Job, max_steps: int | None,
                  data_plugin: str | None) -> tuple[JobResult, str]:
    """The task a worker runs: one job with one torch thread, on the data set of the worker plugin
    `data_plugin` (None: `provider.load()` in this process). Returns the result and the worker's
    code fingerprint."""
    init_worker()
    data = None
    if data_plugin is not None:
        from distributed import get_worker

        plugin = get_worker().plugins.get(data_plugin)
        if plugin is None:
            raise RuntimeError(f"worker has no data set plugin {data_plugin!r}")
        data = plugin.data
    return run_job(provider, job, max_steps, data=data), _worker_fingerprint()


@contextmanager
def connect(scheduler: str, n_workers: int = 1, timeout: float = CONNECT_TIMEOUT_S) -> Iterator["Client"]:
    """A Dask client for `scheduler` ("local": a new LocalCluster of `n_workers` processes, closed
    on exit). ConnectionError naming the address when the scheduler does not answer in `timeout` s."""
    import dask
    from distributed import Client, LocalCluster

    scheduler = check_address(scheduler)
    cluster = None
    if scheduler == "local":
        with warnings.catch_warnings():
            # the scheduler's HTTP endpoint (health checks) takes another port when 8787 is busy
            warnings.filterwarnings("ignore", message="Port .* is already in use")
            # worker-saturation 1.0: the scheduler gives a 1-thread worker one task at a time and
            # keeps the rest in its own queue. Dask's default (1.1) gives it two, so while one worker
            # restarts after a crash the other holds a running and a waiting task, and a second
            # crash there is blamed on the waiting one too: an innocent job could then reach
            # KilledWorker (a timing-dependent failure, seen under load).
            with dask.config.set({"distributed.scheduler.worker-saturation": 1.0}):
                cluster = LocalCluster(
                    n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                    scheduler_kwargs={"allowed_failures": ALLOWED_FAILURES},
                )
        client = Client(cluster, timeout=timeout)
    else:
        try:
            client = Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError) as exc:
            raise ConnectionError(
                f"Dask scheduler {scheduler} did not answer within {timeout:g} s ({type(exc).__name__}: "
                f"{exc}); is `dask scheduler` running there and reachable?"
            ) from None
        except Exception as exc:  # something else answered: e.g. an HTTP server sends no Dask frames
            raise ConnectionError(
                f"{scheduler} did not answer as a Dask scheduler ({type(exc).__name__}: "
                f"{str(exc)[:200]}); is that the scheduler's address (default port 8786, not its dashboard)?"
            ) from None
    try:
        yield client
    finally:
        if cluster is not None:
            cluster.close()  # before the client: closing the client first made the workers log
            # heartbeat errors to a scheduler already gone
        client.close()


def check_workers_code(client: "Client") -> None:
    """ValueError if a connected worker imports other benchmark code than this client (workers
    that join later are checked job by job in `run_jobs`)."""
    mine = store.code_fingerprint()
    theirs = client.run(_worker_fingerprint)
    other = sorted(addr for addr, fp in theirs.items() if fp != mine)
    if other:
        raise ValueError(
            f"Dask worker(s) {', '.join(other)} run other code than this client (code fingerprint "
            f"differs: install the same commit of pecan-study there)"
        )


def share_data(client: "Client", data: BenchmarkData) -> str:
    """Register `data` as a worker plugin (see `SharedData`); returns its name."""
    name = f"pecan-benchmark-data-{uuid.uuid4().hex}"
    client.register_plugin(SharedData(data), name=name)
    return name


def worker_slots(client: "Client") -> int:
    """Jobs to keep on the cluster: one per worker thread (at least one, for a cluster that is
    still scaling up). More would queue jobs on a worker, and Dask blames every job on a worker
    that dies for its death."""
    return max(1, sum(client.nthreads().values()))


def run_jobs(client: "Client", provider: EnvProvider, todo: list[Job], max_steps: int | None,
             data: BenchmarkData) -> Iterator[JobResult]:
    """Run every job on the cluster, yield results as they finish (any order). Jobs are handed out
    as worker threads free up (`worker_slots`). On exit (also on Ctrl-C or an error in the consumer) the
    jobs not yet finished are cancelled and the data plugin is removed from the cluster."""
    from distributed import KilledWorker, as_completed

    if not todo:
        return
    mine = store.code_fingerprint()
    plugin = share_data(client, data)
    waiting = list(reversed(todo))
    futures: dict[Any, Job] = {}
    running = as_completed()

    def submit_more() -> None:
        busy = sum(1 for f in futures if not f.done())
        for _ in range(worker_slots(client) - busy):
            if not waiting:
                return
            job = waiting.pop()
            key = f"benchmark-{job.method}-run{job.run}-seed{job.seed}-dim{job.style_dim}-n{job.n_demos}-{uuid.uuid4().hex}"
            fut = client.submit(run_on_worker, provider, job, max_steps, plugin, retries=TASK_RETRIES,
                                pure=False, key=key)
            futures[fut] = job
            running.add(fut)

    try:
        submit_more()
        for fut in running:
            job = futures.pop(fut)
            try:
                res, fingerprint = fut.result()
                if fingerprint != mine:
                    res = JobResult(job, error="the worker that ran it imports other code than this "
                                               "client (code fingerprint differs); row not kept")
            except KilledWorker as exc:
                res = JobResult(job, error=f"KilledWorker: every worker that ran it died ({exc})")
            except Exception as exc:  # e.g. the task could not be unpickled on the worker
                res = JobResult(job, error=f"{type(exc).__name__}: {exc}")
            fut.release()
            submit_more()
            yield res
    finally:
        if futures:
            client.cancel(list(futures))
        try:
            client.unregister_worker_plugin(plugin)
        except Exception:  # the cluster is gone (e.g. closed under us): nothing to clean up
            pass
