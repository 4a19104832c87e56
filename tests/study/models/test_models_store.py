"""The shared model store (`study.models.store`): one training however many processes ask at
once, atomic writes, and the study's models built through it."""

from __future__ import annotations

import json
import multiprocessing as mp
import runpy
import threading
import time
from pathlib import Path

import pytest

from study.models import store, training
from study.models.paths import driving_model_path, robot_model_dir, sidecar

HELPER = Path(__file__).with_name("model_store_proc.py")


def test_two_processes_preparing_the_same_model_train_it_once(tmp_path: Path) -> None:
    ctx = mp.get_context("spawn")
    go = tmp_path / "go"
    outs = [tmp_path / f"out{i}" for i in range(2)]
    procs = [ctx.Process(target=runpy.run_path, args=(str(HELPER),),
                         kwargs={"init_globals": {"STORE": str(tmp_path), "GO": str(go), "OUT": str(o)}})
             for o in outs]
    for p in procs:
        p.start()
    time.sleep(1.5)  # both interpreters up and waiting for GO
    go.touch()
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    trainings = (tmp_path / "trainings.txt").read_text().split()
    assert len(trainings) == 1  # trained once, by one of the two
    digests = [o.read_text() for o in outs]
    assert digests[0] == digests[1] and len(digests[0]) == 64  # both loaded the same bytes


def test_the_store_writes_through_the_one_atomic_write() -> None:
    """The store's writes are the project's one atomic write (its tests: tests/atomic_files),
    durable by default (flushed to disk before the rename)."""
    import inspect

    import atomic_files

    assert store.write_atomic is atomic_files.write_atomic
    assert store.write_text_atomic is atomic_files.write_text_atomic
    assert inspect.signature(store.write_atomic).parameters["fsync"].default is True


def test_lock_names_are_kept_apart(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path))
    assert store.lock_path("robot-P01").name == "robot-P01.lock"
    assert store.lock_path("robot-a/b") != store.lock_path("robot-a_b")  # sanitised, never merged
    assert store.lock_path("robot-a/b").parent == tmp_path / ".locks"
    with pytest.raises(ValueError, match="needs a name"):
        store.lock_path("")


def test_exclusive_lock_excludes_threads_too(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path))
    inside, overlaps = [0], []

    def work() -> None:
        with store.locked("x"):
            inside[0] += 1
            overlaps.append(inside[0])
            time.sleep(0.05)
            inside[0] -= 1

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert overlaps == [1, 1, 1, 1]


def test_driving_model_trained_once_when_asked_together(tmp_path: Path, monkeypatch) -> None:
    """`ensure_driving_model` from two threads: the second waits, then finds the first's model."""
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path))
    calls = []

    def fake_train(path: Path, progress) -> None:
        calls.append(1)
        time.sleep(0.3)
        store.write_atomic(path, lambda tmp: tmp.write_bytes(b"ckpt"))
        store.write_text_atomic(sidecar(path), json.dumps({"prepared_at": time.time()}))

    monkeypatch.setattr(training, "_train_driving", fake_train)
    monkeypatch.setattr(training, "cached_driving_model_is_current", lambda p: p.is_file())
    threads = [threading.Thread(target=training.ensure_driving_model) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(calls) == 1 and driving_model_path().read_bytes() == b"ckpt"
    # Retrain clicked on two servers at once: the later request finds a model prepared after it
    asked = time.time() - 10.0
    training.ensure_driving_model(force=True, requested_at=asked)
    assert len(calls) == 1
    training.ensure_driving_model(force=True)  # an explicit retrain without a request time trains
    assert len(calls) == 2


def test_robot_preparation_requested_twice_at_once_trains_once(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path))
    calls = []

    def fake_train(code: str, progress, seed: int, tries: int, workers=None, max_steps=None) -> None:
        calls.append(code)
        time.sleep(0.3)
        d = robot_model_dir(code)
        store.write_text_atomic(d / "meta.json", json.dumps({"prepared_at": time.time()}))

    monkeypatch.setattr(training, "_train_robot", fake_train)
    asked = time.time()
    threads = [threading.Thread(target=training.prepare_robot_models, args=("R07",), kwargs={"requested_at": asked})
               for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert calls == ["R07"]
