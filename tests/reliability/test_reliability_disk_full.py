"""Disk full (issue 19): on a small tmpfs a full disk refuses the write with a clear error, loses no
acknowledged row, the commands say so on one line, and writing works again once space is freed.

Needs `mount -t tmpfs` (root with CAP_SYS_ADMIN); skipped with the reason otherwise.
"""

from __future__ import annotations

import errno
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy.exc import OperationalError

from db import enrollment, event_log
from db.models import utcnow
from db.export import read_tables
from db.session import init_db

SIZE = "4m"


@pytest.fixture()
def small_disk(tmp_path: Path) -> Iterator[Path]:
    mount = tmp_path / "disk"
    mount.mkdir()
    try:
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={SIZE},mode=0700", "tmpfs", str(mount)],
                              capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        pytest.skip(f"cannot mount a tmpfs here ({exc}); the disk-full test needs root with CAP_SYS_ADMIN")
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({done.stderr.strip() or done.returncode}); "
                    "the disk-full test needs root with CAP_SYS_ADMIN")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True, timeout=30)


def _fill(path: Path) -> None:
    """Write `path` until the file system is full."""
    chunk = b"\0" * 65536
    with path.open("wb") as fh:
        try:
            while True:
                fh.write(chunk)
                fh.flush()
        except OSError as exc:
            assert exc.errno == errno.ENOSPC, exc
    # the last partial chunk may still sit in the buffer: closing raised nothing more


def test_full_disk_loses_no_acknowledged_row_and_recovers(small_disk: Path, run, one_line_error) -> None:
    url = f"sqlite:///{small_disk / 'study.sqlite'}"
    engine = init_db(url)
    enrollment.ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"], now=utcnow())
    reg = enrollment.register_participant(engine, "P01", "driving", now=utcnow())
    filler = small_disk / "filler"
    try:
        _fill(filler)
    except OSError:
        pass
    acknowledged, error = [], None
    for i in range(5000):
        try:
            acknowledged.append(event_log.log_event(engine, "note", f"row {i} " + "x" * 2000, session_id=reg.session_id, now=utcnow()))
        except OperationalError as exc:
            error = exc
            break
    assert error is not None, "the disk never filled up"
    assert "full" in str(error.orig).lower()
    # the commands say it on one line
    one_line_error(run("participants", "add", "P02", "--study", "driving", "--url", url), "disk is full")
    one_line_error(run("db", "export", "--out", small_disk / "export", "--url", url), "No space left on device")
    engine.dispose()
    filler.unlink()
    engine = init_db(url)
    kept = read_tables(engine)["events"]
    assert set(acknowledged) <= set(kept["id"])  # every acknowledged row survived
    assert len(kept[kept["kind"] == "note"]) == len(acknowledged)  # the refused one was not half-written
    event_log.log_event(engine, "note", "after the disk was freed", session_id=reg.session_id, now=utcnow())  # retry works
    assert run("participants", "add", "P02", "--study", "driving", "--url", url)[0] == 0
    engine.dispose()
