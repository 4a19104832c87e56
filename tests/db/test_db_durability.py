"""Durability and concurrency: SIGKILLed writers lose nothing acknowledged; parallel writers
into one database get every row, numbered without gaps or duplicates, and see no error."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sqlalchemy import select

from db import enrollment, recording
from db.models import Attempt as AttemptRow
from db.models import AttemptOutcome, utcnow
from db.values import Attempt, NewTarget
from db.session import init_db, session_scope

WRITER = Path(__file__).with_name("db_writer_proc.py")


def _target(engine) -> int:
    enrollment.ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"], now=utcnow())
    sid = enrollment.register_participant(engine, "C01", "driving", now=utcnow()).session_id
    block = recording.start_block(engine, sid, "pecan", 0, "test", now=utcnow())
    return recording.add_target(engine, block, NewTarget(index=0, task=None, style=(70.0, 20.0), tolerance=(15.0, 5.0),
                                                    limit=None, preview_allowed=False), now=utcnow())


def _spawn(url: str, target_id: int, n: int, worker: str, go: Path | None = None) -> subprocess.Popen:
    args = [sys.executable, str(WRITER), url, str(target_id), str(n), worker]
    if go is not None:
        args.append(str(go))
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_rows_acknowledged_before_sigkill_survive(db_url: str) -> None:
    engine = init_db(db_url)
    target_id = _target(engine)
    proc = _spawn(db_url, target_id, 0, "k")
    acknowledged: list[int] = []
    deadline = time.monotonic() + 60
    while len(acknowledged) < 40 and time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        acknowledged.append(int(line))
    os.kill(proc.pid, signal.SIGKILL)
    rest, err = proc.communicate(timeout=30)
    acknowledged += [int(x) for x in rest.split()]  # printed after commit, before the kill
    assert proc.returncode == -signal.SIGKILL
    assert len(acknowledged) >= 40, err
    engine.dispose()
    engine = init_db(db_url)  # a fresh connection, as after a restart
    with session_scope(engine, read_only=True) as s:
        stored = set(s.scalars(select(AttemptRow.id)))
        outcome_ids = set(s.scalars(select(AttemptOutcome.attempt_id)))
        numbers = sorted(s.scalars(select(AttemptRow.number)))
        if engine.dialect.name == "sqlite":
            assert s.execute(select(1).where(False)).all() == []
            assert s.connection().exec_driver_sql("PRAGMA integrity_check").scalar() == "ok"
    assert set(acknowledged) <= stored
    assert set(acknowledged) <= outcome_ids  # an attempt and its outcomes commit together
    assert numbers == list(range(1, len(numbers) + 1))
    # the target is still usable after the crash
    click = Attempt(kind="click", is_real=True, latent=(0.0, 0.0))
    assert recording.record_attempt(engine, target_id, click, now=utcnow()).attempt.number == len(numbers) + 1
    engine.dispose()


def _concurrent_writers(url: str, tmp_path: Path, n_proc: int, n_each: int) -> None:
    engine = init_db(url)
    target_id = _target(engine)
    go = tmp_path / "go"
    procs = [_spawn(url, target_id, n_each, f"w{i}", go) for i in range(n_proc)]
    go.touch()
    results = [p.communicate(timeout=600) for p in procs]
    for p, (out, err) in zip(procs, results):
        assert p.returncode == 0, err
        assert err == "", err  # no error (and no warning) surfaced
        assert len(out.split()) == n_each
    with session_scope(engine, read_only=True) as s:
        rows = s.execute(select(AttemptRow.number, AttemptRow.action_key)).all()
        n_outcomes = len(s.scalars(select(AttemptOutcome.id)).all())
    engine.dispose()
    total = n_proc * n_each
    assert len(rows) == total and n_outcomes == total
    assert sorted(r.number for r in rows) == list(range(1, total + 1))
    expected = {f"w{i}-{j}" for i in range(n_proc) for j in range(n_each)}
    assert {r.action_key for r in rows} == expected


def test_concurrent_writers_small(db_url: str, tmp_path: Path) -> None:
    _concurrent_writers(db_url, tmp_path, n_proc=4, n_each=50)


@pytest.mark.slow
def test_eight_writers_two_hundred_attempts_each(db_url: str, tmp_path: Path) -> None:
    _concurrent_writers(db_url, tmp_path, n_proc=8, n_each=200)


def test_concurrent_registrations_stay_balanced(engine) -> None:
    """Stations enrolling at the same moment get distinct enrollment ranks and balanced orders."""
    from concurrent.futures import ThreadPoolExecutor

    enrollment.ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"], now=utcnow())
    with ThreadPoolExecutor(max_workers=6) as pool:
        regs = list(pool.map(lambda i: enrollment.register_participant(engine, f"S{i:02d}", "driving", now=utcnow()),
                             range(24)))
    assert sorted(r.enrollment_index for r in regs) == list(range(24))
    assert sum(r.order_index for r in regs) == 12
    by_rank = sorted(regs, key=lambda r: r.enrollment_index)
    assert [r.order_index for r in by_rank] == [0, 1] * 12
