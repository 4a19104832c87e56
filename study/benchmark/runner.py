"""Run the simulation benchmark: methods x runs (x sweep settings), results appended as runs finish.

Profiles (`BenchmarkConfig.profile`, `pecan.methods.PROFILES`): "ours" trains today's methods,
"paper" every method as its paper or reference code trains it; every row carries its profile and a
file is resumed only under the profile that made it.

Seeds: run r uses seed = base_seed + r for every method (a paired design). The seed picks the random
unlabeled demos (and Ours-X's intermediate labelled ones) of the training set and initialises the
model (weights, sampling noise). Jobs are independent, so `jobs` changes only the speed: the same
arguments give the same numbers. A job that raises is reported with its seed; the others go on, and
rerunning the same command redoes only the missing (method, run) rows.
"""

from __future__ import annotations

import math
import multiprocessing
import time
import traceback
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from contextlib import closing
from typing import Any, Callable, Iterator

from study.benchmark import store
from study.benchmark.envs import BenchmarkData, EnvProvider, Selection
from study.benchmark.evaluate import ENCODER_METRICS, METRICS, evaluate

EXTREMES_PER_TASK = 4  # the 4 corners of the 2D driving style square


@dataclass(frozen=True)
class BenchmarkConfig:
    """What identifies a benchmark: a rerun must match all of it to resume."""

    env: str
    methods: tuple[str, ...]
    runs: int
    base_seed: int = 0
    style_dims: tuple[int, ...] | None = None  # canonical-space dimensionality sweep
    n_demos: tuple[int, ...] | None = None  # training-set size sweep (8 extremes + random)
    max_steps: int | None = None  # cap on optimiser steps (smoke tests); None = tuned defaults
    profile: str = "ours"  # which settings the methods train with (`pecan.methods.PROFILES`)

    def validate(self) -> None:
        from pecan.methods import get_method

        for name in self.methods:
            get_method(name, self.profile)
        if not self.methods:
            raise ValueError("no methods given")
        if len(set(self.methods)) != len(self.methods):
            raise ValueError(f"methods listed twice: {list(self.methods)}")
        if self.runs < 1:
            raise ValueError(f"runs must be >= 1; got {self.runs}")
        if self.base_seed < 0:
            raise ValueError(f"seed must be >= 0; got {self.base_seed}")
        for d in self.style_dims or ():
            if d < 1:
                raise ValueError(f"style dims must be >= 1; got {d}")
        if self.max_steps is not None and self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1; got {self.max_steps}")

    @property
    def sweep_columns(self) -> list[str]:
        return [c for c, v in (("style_dim", self.style_dims), ("n_demos", self.n_demos)) if v]

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


@dataclass(frozen=True)
class Job:
    """One trained model: a method, a run index and its seed, and the sweep settings."""

    method: str
    run: int
    seed: int
    style_dim: int | None = None  # None: the environment's true style dimension
    n_demos: int | None = None  # None: the default 16
    profile: str = "ours"  # the benchmark profile whose settings the method trains with

    def key(self, sweep_columns: list[str]) -> tuple:
        return (self.profile, self.method, self.run, *(getattr(self, c) for c in sweep_columns))


@dataclass
class JobResult:
    job: Job
    metrics: dict[str, float] = field(default_factory=dict)
    train_seconds: float = 0.0
    eval_seconds: float = 0.0
    cpu_seconds: float = 0.0  # CPU of the worker process for training + scoring (a load inflates it least)
    error: str | None = None


def n_random_per_task(n_demos: int | None, n_tasks: int, extremes_per_task: int = EXTREMES_PER_TASK,
                      default: int = 4) -> int:
    """Random unlabeled demos per task for a training set of `n_demos` (None: `default`), with
    `extremes_per_task` labelled extremes per task (an env's `n_extremes_per_task`)."""
    if n_demos is None:
        return default
    extremes = extremes_per_task * n_tasks
    rest = n_demos - extremes
    if rest < 0 or rest % n_tasks:
        raise ValueError(
            f"n_demos={n_demos} does not fit: it must be {extremes} extremes plus a multiple of "
            f"{n_tasks} random demos (e.g. 16, 32, 48, 64)"
        )
    return rest // n_tasks


def _selection_sizes(provider: EnvProvider) -> tuple[int, int]:
    """(extremes per task, default random per task) an env declares; driving's 4 and 4 otherwise."""
    return (int(getattr(provider, "n_extremes_per_task", EXTREMES_PER_TASK)),
            int(getattr(provider, "default_n_random_per_task", 4)))


def training_selection(provider: EnvProvider, data: BenchmarkData, seed: int, n_demos: int | None = None,
                       label_mode: str = "extremes") -> Selection:
    """The training set a benchmark job of `seed` trains on: the env's extremes plus its default
    (or `n_demos`-sized) random demos per task, labelled as `label_mode` asks ("extremes" for
    PECAN; a method's `selection`). What `run_job` uses, for scripts that train outside it."""
    k = n_random_per_task(n_demos, data.n_tasks, *_selection_sizes(provider))
    return provider.select(data, seed, k, label_mode)


def plan(cfg: BenchmarkConfig) -> list[Job]:
    """Every job of the benchmark, in a fixed order (runs outermost so early results cover all methods)."""
    jobs = []
    for run in range(cfg.runs):
        for dim in cfg.style_dims or (None,):
            for n in cfg.n_demos or (None,):
                for method in cfg.methods:
                    jobs.append(Job(method, run, cfg.base_seed + run, dim, n, cfg.profile))
    return jobs


_DATA: dict[EnvProvider, BenchmarkData] = {}


def _data(provider: EnvProvider) -> BenchmarkData:
    if provider not in _DATA:
        _DATA[provider] = provider.load()
    return _DATA[provider]


def run_job(provider: EnvProvider, job: Job, max_steps: int | None = None,
            data: BenchmarkData | None = None) -> JobResult:
    """Select the training set, train, score on Ξ. Exceptions become `JobResult.error`.

    `data`: the provider's data set if the caller already has it (a Dask cluster ships the
    client's copy); None loads it once per process (`provider.load()`)."""
    import numpy as np

    from pecan.methods import get_method, training_labels

    result = JobResult(job)
    cpu = time.process_time()
    try:
        data = _data(provider) if data is None else data
        spec = get_method(job.method, job.profile)
        sel = training_selection(provider, data, job.seed, job.n_demos, spec.selection)
        labels = training_labels(spec, sel.labels, data.task_ids[sel.indices])
        dim = data.style_dim if job.style_dim is None else job.style_dim
        started = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # e.g. PECAN's style_dim vs label-class warning in sweeps
            corners = data.label_corners if spec.labels == "extremes" else None
            measure = _style_measure(provider, data, sel) if spec.uses_measure else None
            model = spec(data.trajectories[sel.indices], labels, data.n_tasks, dim, job.seed, max_steps, corners,
                         measure)
        result.train_seconds = time.perf_counter() - started
        started = time.perf_counter()
        result.metrics = {k: float(v) for k, v in evaluate(model, data, provider, sel).items()}
        result.eval_seconds = time.perf_counter() - started
        result.cpu_seconds = time.process_time() - cpu
        # decoded metrics are NaN where they do not apply (a sweep's other style dimension)
        if not all(np.isfinite(result.metrics[m]) for m in ENCODER_METRICS):
            raise FloatingPointError(f"non-finite metrics {result.metrics}")
    except Exception as exc:  # report any failure with its seed; the benchmark goes on
        result.error = f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=4)}"
    return result


def _style_measure(provider: EnvProvider, data: BenchmarkData, sel: object) -> object:
    """The env's differentiable style measure for a training selection; ValueError without one."""
    build = getattr(provider, "style_measure", None)
    if build is None:
        raise ValueError(f"env {provider.name!r} has no differentiable style measure (needed by pecan-measured)")
    return build(data, sel)


def init_worker() -> None:
    """One torch thread in this process (a worker runs one job at a time)."""
    import torch

    torch.set_num_threads(1)


def finished_keys(out: Path, sweep_columns: list[str]) -> set[tuple]:
    """Keys (profile, method, run, sweep settings) of the jobs whose every metric row is already in
    `out` (a row of another profile never counts as a job of this one)."""
    seen: dict[tuple, set[str]] = {}
    for row in store.read_rows(out):
        key = (row["profile"], row["method"], int(row["run"]), *(int(row[c]) for c in sweep_columns))
        seen.setdefault(key, set()).add(row["metric"])
    return {k for k, m in seen.items() if set(ENCODER_METRICS) <= m}


def check_resumable(out: Path, cfg: BenchmarkConfig) -> None:
    """Raise ValueError unless `out` was made by the same arguments and the same method, data and
    benchmark code (`store.code_fingerprint`), so it can be resumed."""
    side = store.read_sidecar(out)
    if side is None:
        raise ValueError(f"{out} exists without its sidecar {store.sidecar_path(out).name}; use --force to overwrite")
    old = side.get("config", {})
    new = cfg.to_dict()
    diff = [f"{k}: {old.get(k)!r} -> {new[k]!r}" for k in new if old.get(k) != new[k]]
    if diff:
        raise ValueError(f"{out} was made with other arguments ({'; '.join(diff)}); use --force to start over")
    if store.read_header(out) != store.columns(cfg.sweep_columns):
        raise ValueError(f"{out} has unexpected columns {store.read_header(out)}; use --force to start over")
    made_by = (side.get("versions") or {}).get("code_fingerprint")
    if made_by != store.code_fingerprint():
        why = "records no code fingerprint" if made_by is None else "was made by other code"
        raise ValueError(
            f"{out} {why} (the sources of {', '.join(store.FINGERPRINT_PACKAGES)} changed since, so "
            "its rows would not match new ones); use --force to start over or another --out"
        )


@dataclass
class BenchmarkOutcome:
    """What a call did: results of the jobs run now, the jobs skipped (already done), wall time."""

    results: list[JobResult]
    skipped: int
    wall_seconds: float

    @property
    def failures(self) -> list[JobResult]:
        return [r for r in self.results if r.error]


def _pool_results(provider: EnvProvider, todo: list[Job], max_steps: int | None, jobs: int) -> Iterator[JobResult]:
    """Run `todo` on a pool of `jobs` spawned processes; yield results as they finish."""
    ctx = multiprocessing.get_context("spawn")  # no fork of a process that imported torch
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=init_worker)
    try:
        futures = {pool.submit(run_job, provider, job, max_steps): job for job in todo}
        for fut in as_completed(futures):
            try:
                res = fut.result()
            except Exception as exc:  # a worker died (e.g. killed): report, keep the rest
                res = JobResult(futures[fut], error=f"{type(exc).__name__}: {exc}")
            yield res
    except BaseException:  # Ctrl-C or generator closed early: stop the workers now
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def _rows(env: str, res: JobResult, sweep_columns: list[str]) -> list[dict[str, Any]]:
    job = res.job
    base = {"env": env, "profile": job.profile, "method": job.method, "run": job.run, "seed": job.seed}
    base.update({c: getattr(job, c) for c in sweep_columns})
    # a metric that does not apply to a job (decoded metrics in a style-dimension sweep) is NaN
    # and gets no row
    return [{**base, "metric": m, "value": repr(res.metrics[m])} for m in METRICS
            if math.isfinite(res.metrics.get(m, float("nan")))]


def run_benchmark(
    cfg: BenchmarkConfig,
    provider: EnvProvider,
    out: Path,
    jobs: int = 1,
    force: bool = False,
    on_result: Callable[[JobResult, int, int], None] | None = None,
    scheduler: str | None = None,
    connect_timeout: float | None = None,
) -> BenchmarkOutcome:
    """Run (or resume) the benchmark into `out`; `on_result(result, done, total)` after each job.

    Where the jobs run: `scheduler=None` in this process (`jobs=1`) or a pool of `jobs` spawned
    processes; "local" a Dask `LocalCluster` of `jobs` worker processes; an address such as
    "tcp://HOST:PORT" the Dask cluster behind it (its workers set the parallelism; `jobs` is
    unused). `connect_timeout` (s, default `dask_backend.CONNECT_TIMEOUT_S`): how long an
    unanswering scheduler is waited for before ConnectionError. The results do not depend on any
    of these."""
    cfg.validate()
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1; got {jobs}")
    if scheduler is None:
        return _run_benchmark(cfg, provider, Path(out), jobs, force, on_result, None)
    from study.benchmark import dask_backend

    timeout = dask_backend.CONNECT_TIMEOUT_S if connect_timeout is None else connect_timeout
    connected = time.perf_counter()
    # connect before touching `out`: an unreachable cluster must not cost a --force'd file
    with dask_backend.connect(scheduler, jobs, timeout) as client:
        connect_seconds = time.perf_counter() - connected
        dask_backend.check_workers_code(client)
        return _run_benchmark(cfg, provider, Path(out), jobs, force, on_result, client,
                              {"scheduler": scheduler, "connect_seconds": connect_seconds})


def _run_benchmark(cfg: BenchmarkConfig, provider: EnvProvider, out: Path, jobs: int, force: bool,
                   on_result: Callable[[JobResult, int, int], None] | None, client: Any,
                   call_info: dict[str, Any] | None = None) -> BenchmarkOutcome:
    cols = cfg.sweep_columns
    if out.exists() and force:
        out.unlink()
        store.sidecar_path(out).unlink(missing_ok=True)
    done: set[tuple] = set()
    side: dict[str, Any] = {}
    if out.exists():
        check_resumable(out, cfg)
        done = finished_keys(out, cols)
        side = store.read_sidecar(out) or {}
    data = _data(provider)  # builds a cached data set once, before any worker needs it
    for n in cfg.n_demos or ():
        n_random_per_task(n, data.n_tasks, *_selection_sizes(provider))
    todo = [j for j in plan(cfg) if j.key(cols) not in done]
    side.update({"config": cfg.to_dict(), "versions": store.versions(), "metrics": list(METRICS)})
    side.setdefault("timings", [])
    side["failures"] = []
    header = store.columns(cols)
    started = time.perf_counter()
    results: list[JobResult] = []

    def record(res: JobResult) -> None:
        results.append(res)
        if res.error is None:
            store.append_rows(out, header, _rows(cfg.env, res, cols))
            side["timings"].append({**asdict(res.job), "train_seconds": res.train_seconds,
                                    "eval_seconds": res.eval_seconds, "cpu_seconds": res.cpu_seconds})
        else:
            side["failures"].append({**asdict(res.job), "error": res.error})
        store.write_sidecar(out, side)  # timings and failures survive an interrupted call
        if on_result is not None:
            on_result(res, len(results), len(todo))

    store.write_sidecar(out, side)
    if client is not None:
        from study.benchmark import dask_backend

        source = dask_backend.run_jobs(client, provider, todo, cfg.max_steps, data)
    elif jobs == 1 or len(todo) <= 1:
        source = (run_job(provider, job, cfg.max_steps) for job in todo)
    else:
        source = _pool_results(provider, todo, cfg.max_steps, jobs)
    with closing(source):  # Ctrl-C: the pool's or the cluster's unfinished jobs are stopped
        for res in source:
            record(res)
    wall = time.perf_counter() - started
    call = {"jobs": jobs, "n_trained": len(todo), "seconds": wall, **(call_info or {})}
    side.setdefault("wall_seconds_per_call", []).append(call)
    store.write_sidecar(out, side)
    return BenchmarkOutcome(results, len(done), wall)
