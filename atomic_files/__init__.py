"""Atomic file writes, the project's one home of the rule (issue 36 item 4).

A file is written under a temporary name beside its final one (same directory, so the same file
system) and moved over it with `os.replace`, which is atomic there: a reader, or a process that
crashed halfway, sees the old file or the new one, never half of one. On failure the old file is
untouched and the temporary removed. The temporary name is unique to the process and thread and
keeps the final name's suffix (writers such as `numpy.savez` add one when it is missing).

This package imports no other package of the project, so every one of them (the libraries
`pecan`, `analysis`, ... and the study) may use it (`tests/test_layout.py`).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from pathlib import Path

__all__ = ["temporary_beside", "write_atomic", "write_text_atomic"]


def temporary_beside(path: str | os.PathLike) -> Path:
    """A temporary name beside `path`, unique to this process and thread, e.g.
    `models/.driving.4242.1399.tmp.pt` for `models/driving.pt`."""
    path = Path(path)
    return path.with_name(f".{path.stem}.{os.getpid()}.{threading.get_ident()}.tmp{path.suffix}")


def write_atomic(path: str | os.PathLike, write: Callable[[Path], object], *, fsync: bool = True) -> Path:
    """Write `path` atomically: `write(tmp)` writes the temporary file (creating the parent
    directories first), which is flushed to disk when `fsync` (a power cut then keeps the new
    file too) and moved over `path` in one step. Returns `path`; `write`'s error propagates with
    the old file untouched and no temporary left."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_beside(path)
    try:
        write(tmp)
        if fsync:
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def write_text_atomic(path: str | os.PathLike, text: str, *, fsync: bool = True) -> Path:
    """`write_atomic` for a text file (UTF-8)."""
    return write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"), fsync=fsync)
