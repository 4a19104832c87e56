"""Heavy work off the server's threads: a small pool of worker processes per app server.

Streamlit serves every browser session in a thread of one process, and pybullet's client is one
per process behind `study.envs.robot_scene.SCENE_LOCK`: run in the server, one participant's
robot preview held up every other participant's. Here robot previews and executions, robot and
driving clip rendering and model preparation run in `$PECAN_STUDY_WORKERS` worker processes
(default 2; 0 runs everything in the calling thread, as before). Each worker has its own pybullet
scene, so two sessions' robot work runs side by side, and the server's threads only wait for
their own result.

`call(fn, *args)` runs `fn(*args)` in a worker; what cannot be pickled (a lambda, a closure, an
object patched in a test) runs in the calling thread instead. Functions of modules loaded from a
file path (the dry-run resources of `PECAN_STUDY_RESOURCES`, the tests' fakes) reach the workers
through `register_path_module`. A worker that dies (a crash in a native library) is replaced and
the call retried once. Workers are started with `spawn` (never `fork` from a threaded server).
This module does not import streamlit.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import multiprocessing as mp
import os
import pickle
import sys
import tempfile
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from types import ModuleType
from typing import Any, Callable, Optional

from atomic_files import write_text_atomic

ENV = "PECAN_STUDY_WORKERS"
DEFAULT_WORKERS = 2
CALL_TIMEOUT_S = 600.0  # one rendering, execution or training; a robot backend has its own timeout
_POOL: Optional[ProcessPoolExecutor] = None
_POOL_LOCK = threading.Lock()
_PATH_MODULES: dict[str, str] = {}  # module name -> file, for modules loaded by path


def n_workers() -> int:
    """`$PECAN_STUDY_WORKERS` (default 2; 0: no worker processes). ValueError names a bad value."""
    raw = os.environ.get(ENV, str(DEFAULT_WORKERS)).strip()
    try:
        n = int(raw)
    except ValueError:
        raise ValueError(f"{ENV} must be a whole number of worker processes (0 = none), got {raw!r}") from None
    if n < 0:
        raise ValueError(f"{ENV} must be 0 or more, got {n}")
    return n


def register_path_module(module: ModuleType) -> None:
    """Let workers import `module`, which was loaded from its file rather than by name."""
    if getattr(module, "__file__", None):
        _PATH_MODULES[module.__name__] = str(module.__file__)


def _load_path_modules(modules: tuple[tuple[str, str], ...]) -> None:
    for name, file in modules:
        if name in sys.modules:
            continue
        spec = importlib.util.spec_from_file_location(name, file)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)


PARENT_POLL_S = 0.5  # how often a worker checks that its server still lives


def _exit_with_parent(parent: int, poll_s: float = PARENT_POLL_S) -> None:
    """In a worker: end this process once `parent` (the server) is gone. A server killed with
    SIGKILL (the OOM killer, a crash) runs no clean-up, and its workers (~430 MB each) used to
    stay; the kernel then re-parents them, which `os.getppid()` shows."""
    while os.getppid() == parent:
        time.sleep(poll_s)
    os._exit(0)


def _init_worker() -> None:
    """Worker start: offscreen SDL, one torch/BLAS thread (the pool is the parallelism); a thread
    that ends the worker when its server dies."""
    os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    threading.Thread(target=_exit_with_parent, args=(os.getppid(),), name="exit-with-server", daemon=True).start()


def _run(modules: tuple[tuple[str, str], ...], payload: bytes) -> Any:
    """In a worker: make path-loaded modules importable, unpickle the call and run it."""
    _load_path_modules(modules)
    fn, args, kwargs = pickle.loads(payload)
    return fn(*args, **kwargs)


def pool() -> Optional[ProcessPoolExecutor]:
    """The process's worker pool (started on first use), or None with `$PECAN_STUDY_WORKERS=0`."""
    global _POOL
    n = n_workers()
    if n == 0:
        return None
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"), initializer=_init_worker)
        return _POOL


def _reset(broken: ProcessPoolExecutor) -> None:
    global _POOL
    with _POOL_LOCK:
        if _POOL is broken:
            _POOL = None
    broken.shutdown(wait=False, cancel_futures=True)


def shutdown() -> None:
    """Stop the worker processes (tests; they also end with the server)."""
    global _POOL
    with _POOL_LOCK:
        p, _POOL = _POOL, None
    if p is not None:
        p.shutdown(wait=True, cancel_futures=True)


def _payload(fn: Callable[..., Any], args: tuple, kwargs: dict) -> Optional[bytes]:
    try:
        return pickle.dumps((fn, args, kwargs))
    except (pickle.PicklingError, TypeError, AttributeError):
        return None  # a lambda, closure or local class: runs in the calling thread


def _submit(p: Optional[ProcessPoolExecutor], fn: Callable[..., Any], args: tuple, kwargs: dict) -> Future:
    payload = _payload(fn, args, kwargs) if p is not None else None
    if p is None or payload is None:
        fut: Future = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 (handed to the caller through the future)
            fut.set_exception(exc)
        return fut
    return p.submit(_run, tuple(_PATH_MODULES.items()), payload)


def submit(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Future:
    """Start `fn(*args, **kwargs)` in a worker (in this thread, already finished, when there is
    no pool or the call cannot be pickled); a `concurrent.futures.Future`."""
    return _submit(pool(), fn, args, kwargs)


def call(fn: Callable[..., Any], *args: Any, timeout: float = CALL_TIMEOUT_S, **kwargs: Any) -> Any:
    """`fn(*args, **kwargs)` run in a worker process; its exceptions are raised here. A worker
    that dies is replaced and the call retried once (then RuntimeError)."""
    for attempt in (1, 2):
        p = pool()
        try:
            return _submit(p, fn, args, kwargs).result(timeout)
        except BrokenProcessPool as exc:
            if p is not None:
                _reset(p)
            if attempt == 2:
                raise RuntimeError(f"a worker process died twice running {getattr(fn, '__name__', fn)!r}") from exc
    raise AssertionError("unreachable")


def timed(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[Any, float, float]:
    """In a worker: `fn(*args, **kwargs)` with when it started and ended (epoch ms), so the caller
    can tell the wait for a free worker from the work itself (`study.app.timing`)."""
    start = time.time() * 1000.0
    out = fn(*args, **kwargs)
    return out, start, time.time() * 1000.0


# ------------------------------------------------------------------ progress from a worker
def _with_progress(fn: Callable[..., Any], where: str, args: tuple, kwargs: dict) -> Any:
    """In a worker: run `fn(*args, progress, **kwargs)`, writing each progress report to `where`."""

    def report(frac: float, message: str) -> None:
        write_text_atomic(where, json.dumps([float(frac), str(message)]), fsync=False)

    return fn(*args, report, **kwargs)


def call_with_progress(fn: Callable[..., Any], *args: Any, progress: Optional[Callable[[float, str], None]] = None,
                       poll_s: float = 0.5, tick: Optional[Callable[[], None]] = None, **kwargs: Any) -> Any:
    """`fn(*args, progress, **kwargs)` in a worker (model preparation), relaying its progress
    reports (fraction, message) to `progress` in this thread every `poll_s` seconds; `tick` is
    called at every poll without a new report (e.g. to refresh a time elapsed)."""
    with tempfile.TemporaryDirectory(prefix="pecan-progress-") as d:
        where = os.path.join(d, "progress.json")
        fut = submit(_with_progress, fn, where, args, kwargs)
        last = None
        while True:
            try:
                return fut.result(poll_s)
            except TimeoutError:
                pass
            finally:
                try:
                    now = json.loads(Path(where).read_text())
                except (OSError, ValueError):
                    now = None
                if progress is not None and now is not None and now != last:
                    progress(now[0], now[1])
                    last = now
                elif tick is not None:
                    tick()


# ------------------------------------------------------------------ resources whose heavy parts run in workers
class InWorker:
    """A function whose calls run in a worker (`call`); its other attributes are the function's."""

    def __init__(self, fn: Callable[..., Any]):
        self.fn = fn

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return call(self.fn, *args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        if name == "fn":  # not set yet (copy, unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.fn, name)


class WorkerBackend:
    """A robot backend whose `execute` runs in a worker (the backend object is sent along: a
    simulated arm builds its own pybullet scene there); every other attribute is the backend's."""

    def __init__(self, backend: Any):
        self.backend = backend

    def execute(self, joint_path: Any, task: str) -> Any:
        return call(self.backend.execute, joint_path, task)

    def __getattr__(self, name: str) -> Any:
        if name == "backend":
            raise AttributeError(name)
        return getattr(self.backend, name)


def offload(res: Any) -> Any:
    """A copy of robot resources whose style measure and simulated backend run in workers
    (driving resources unchanged: their measure is a few array operations; a backend with
    `is_real_robot = True` stays in the server). Rendering goes through `call` in `study.app.media`."""
    if n_workers() == 0 or not hasattr(res, "backend"):
        return res
    # a real arm's driver stays in the server: one arm, never driven from two worker processes
    backend = res.backend if getattr(res.backend, "is_real_robot", False) else WorkerBackend(res.backend)
    return dataclasses.replace(res, measure=InWorker(res.measure), backend=backend)


def _ready(hold_s: float) -> int:
    import study.envs.robot  # noqa: F401 (pybullet and the scene's geometry)

    time.sleep(hold_s)  # keeps this worker busy so that the next warm-up call starts another
    return os.getpid()


def warm_up(timeout: float = 120.0) -> float:
    """Start every worker and import the robot scene and the path-loaded modules in each (the app
    calls it at start-up); seconds taken (0 with no pool)."""
    p = pool()
    if p is None:
        return 0.0
    t0 = time.perf_counter()
    modules = tuple(_PATH_MODULES.items())  # loaded in every worker now, not on a participant's click
    futs = [p.submit(_run, modules, pickle.dumps((_ready, (0.2,), {}))) for _ in range(n_workers())]
    for f in futs:
        f.result(timeout)
    return time.perf_counter() - t0


def warm_up_in_background() -> threading.Thread:
    """`warm_up` in a daemon thread: the server answers its first page meanwhile."""
    thread = threading.Thread(target=warm_up, name="pecan-workers-warm-up", daemon=True)
    thread.start()
    return thread
