"""Heavy app work in worker processes (`study.app.workers`): one participant's slow robot preview
does not hold up another participant's execution and clip, a dead worker is replaced."""

from __future__ import annotations

import dataclasses
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from study.app import media, workers
from study_fakes import SceneHoldingBackend, SceneHoldingMeasure, die_once, fake_robot_resources, scene_holding_gif

PREVIEW_S = 4.0  # participant A's slow preview holds the pybullet lock this long
# participant B's execution (0.2 s of pybullet) + clip (0.1 s), started 0.3 s after A's preview,
# must finish within this: well before A lets the lock go (3.7 s after B started), with room for
# a loaded machine's process switching
BOUND_S = 2.5


def _b_delay(n: int, monkeypatch) -> tuple[float, float]:
    """Seconds A's slow preview and B's execution + clip took when B starts 0.3 s after A, with
    `n` worker processes (0: in the server's threads, as before)."""
    monkeypatch.setenv(workers.ENV, str(n))
    workers.shutdown()
    workers.warm_up()
    a = workers.offload(dataclasses.replace(fake_robot_resources(), measure=SceneHoldingMeasure(PREVIEW_S)))
    b = workers.offload(dataclasses.replace(fake_robot_resources(), backend=SceneHoldingBackend(0.2),
                                            render=scene_holding_gif))
    path = np.full((6, 1), 21.0)
    took = {}

    def preview_a() -> None:
        t0 = time.perf_counter()
        a.measure(path, "pick_and_place")
        took["a"] = time.perf_counter() - t0

    thread = threading.Thread(target=preview_a)
    thread.start()
    time.sleep(0.3)
    t0 = time.perf_counter()
    done = b.backend.execute(path, "pick_and_place")
    media._cache.clear()
    gif = media.robot_gif(b, done.executed_path, "pick_and_place")
    took["b"] = time.perf_counter() - t0
    thread.join()
    assert done.style_cm == pytest.approx(21.5) and gif.startswith(b"GIF")
    return took["a"], took["b"]


def test_slow_preview_of_one_session_does_not_delay_another_sessions_click(monkeypatch) -> None:
    try:
        a, b = _b_delay(2, monkeypatch)
        assert a >= PREVIEW_S and b < BOUND_S  # ran side by side, each in its own worker
        # the control: in the server's threads both need the one pybullet lock, so B waits for A
        a0, b0 = _b_delay(0, monkeypatch)
        assert b0 >= PREVIEW_S - 0.3 - 0.05 > BOUND_S
    finally:
        workers.shutdown()


def test_dead_worker_is_replaced_and_the_call_retried(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv(workers.ENV, "1")
    workers.shutdown()
    try:
        assert workers.call(die_once, str(tmp_path / "died")) == "survived"
        assert (tmp_path / "died").exists()
        assert workers.call(int, "7") == 7  # the new pool serves later calls
    finally:
        workers.shutdown()


def test_what_cannot_be_pickled_runs_in_the_calling_thread(monkeypatch) -> None:
    monkeypatch.setenv(workers.ENV, "1")
    me = threading.get_ident()
    try:
        assert workers.call(lambda: threading.get_ident()) == me
    finally:
        workers.shutdown()


def test_exceptions_of_a_worker_reach_the_caller(monkeypatch) -> None:
    monkeypatch.setenv(workers.ENV, "1")
    try:
        with pytest.raises(ValueError, match="invalid literal"):
            workers.call(int, "not a number")
    finally:
        workers.shutdown()


def test_progress_of_a_worker_is_relayed(monkeypatch) -> None:
    monkeypatch.setenv(workers.ENV, "1")
    seen = []
    try:
        out = workers.call_with_progress(_report_twice, 0.6, progress=lambda f, m: seen.append((f, m)), poll_s=0.1)
    finally:
        workers.shutdown()
    assert out == "done" and seen and seen[-1] == (1.0, "finished")


def _report_twice(seconds: float, progress) -> str:
    progress(0.5, "half way")
    time.sleep(seconds)
    progress(1.0, "finished")
    return "done"


def test_bad_worker_count_is_named(monkeypatch) -> None:
    monkeypatch.setenv(workers.ENV, "two")
    with pytest.raises(ValueError, match="PECAN_STUDY_WORKERS.*'two'"):
        workers.n_workers()
    monkeypatch.setenv(workers.ENV, "-1")
    with pytest.raises(ValueError, match="0 or more"):
        workers.n_workers()


def test_offload_keeps_a_real_arm_in_the_server_and_driving_unchanged(monkeypatch) -> None:
    from study_fakes import FakeBackend, fake_driving_resources

    monkeypatch.setenv(workers.ENV, "2")
    sim = workers.offload(fake_robot_resources())
    assert isinstance(sim.backend, workers.WorkerBackend) and isinstance(sim.measure, workers.InWorker)
    arm = FakeBackend()
    arm.is_real_robot = True
    real = workers.offload(dataclasses.replace(fake_robot_resources(), backend=arm))
    assert real.backend is arm
    driving = fake_driving_resources(with_pools=False)
    assert workers.offload(driving) is driving
    monkeypatch.setenv(workers.ENV, "0")
    res = fake_robot_resources()
    assert workers.offload(res) is res


_SERVER_WITH_WORKERS = """
import os, sys, time
os.environ["PECAN_STUDY_WORKERS"] = "2"
from study.app import workers
pool = workers.pool()
futures = [pool.submit(time.sleep, 0.5) for _ in range(2)]
[f.result(120) for f in futures]
import psutil
print(" ".join(str(c.pid) for c in psutil.Process().children()), flush=True)
time.sleep(600)
"""


def test_workers_of_a_server_killed_with_sigkill_end_too(tmp_path: Path) -> None:
    """A server killed outright (SIGKILL: the OOM killer, a crash) runs no clean-up; its workers
    notice they lost their parent and exit instead of holding ~430 MB each (issue 33)."""
    import os
    import signal
    import subprocess
    import sys

    import psutil

    root = Path(__file__).resolve().parents[3]
    server = subprocess.Popen([sys.executable, "-c", _SERVER_WITH_WORKERS], stdout=subprocess.PIPE, text=True,
                              env=dict(os.environ, PYTHONPATH=str(root)), cwd=tmp_path)
    try:
        pids = [int(p) for p in server.stdout.readline().split()]
        assert len(pids) >= 2, pids
        procs = [psutil.Process(p) for p in pids]
        os.kill(server.pid, signal.SIGKILL)
        server.wait()

        def alive(p: psutil.Process) -> bool:
            try:
                return p.is_running() and p.status() != psutil.STATUS_ZOMBIE
            except psutil.NoSuchProcess:
                return False

        _, still = psutil.wait_procs(procs, timeout=60)  # waits for the exits, bounded for a loaded machine
        assert not [p.pid for p in still if alive(p)]
    finally:
        if server.poll() is None:
            server.kill()
        for p in procs if "procs" in locals() else []:
            if alive(p):
                p.kill()  # the test's own leftovers, by pid
