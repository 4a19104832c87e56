"""The model store shared by every app server: a directory, one lock file per model, atomic writes.

Several app processes (on one machine or on hosts mounting the same directory) use one store,
`study.models.paths.models_dir()` (`$PECAN_STUDY_MODELS_DIR`). Two rules make that safe:

- a model is built under an exclusive `fcntl.flock` on `<store>/.locks/<name>.lock`; whoever gets
  the lock first trains, the others wait, then find the model current and only load it
  (`ensure`): a model is trained once however many processes ask at the same moment;
- every file is written next to its final name and moved over it with `os.replace` (atomic on one
  file system; `atomic_files.write_atomic`, re-exported here), so no reader ever sees half a
  checkpoint; readers of a model made of several files
  (a checkpoint and its sidecar) hold the shared lock (`locked(name, shared=True)`) while reading,
  so they never mix an old sidecar with a new checkpoint.

`flock` locks are released by the kernel when their process dies, so a server killed while
training leaves no stale lock (the next one trains again). On NFS, Linux emulates `flock` with
byte-range locks (NFSv4 or `lockd`): the directory must be mounted with locking on.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Callable, TypeVar

from atomic_files import temporary_beside, write_atomic, write_text_atomic
from study.models.paths import models_dir

__all__ = ["ensure", "lock_path", "locked", "tmp_name", "write_atomic", "write_text_atomic"]
T = TypeVar("T")
_SAFE = re.compile(r"[^A-Za-z0-9_.-]")


def lock_path(name: str) -> Path:
    """The lock file of model `name` (other characters than letters, digits and `_.-` are
    replaced, and the name's hash appended so that two names never share a lock)."""
    if not name:
        raise ValueError("a model lock needs a name")
    safe = _SAFE.sub("_", name)
    if safe != name:
        safe += "-" + hashlib.sha1(name.encode()).hexdigest()[:10]
    return models_dir() / ".locks" / f"{safe}.lock"


@contextlib.contextmanager
def locked(name: str, shared: bool = False) -> Iterator[None]:
    """Hold model `name`'s lock: exclusive (building it) or shared (reading its files).

    Blocks until granted. Each call opens the lock file anew, and `flock` treats separate opens
    independently, so threads of one process exclude each other as processes do."""
    path = lock_path(name)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH if shared else fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the flock


def ensure(name: str, is_current: Callable[[], bool], build: Callable[[], T]) -> T | None:
    """Build model `name` unless it is current; at most one process builds it at a time.

    Checks `is_current()` under the exclusive lock (so a process that waited for another's
    training sees its result) and calls `build()` only if it is False. Returns what `build`
    returned, or None if nothing was built."""
    with locked(name):
        if is_current():
            return None
        return build()


# the atomic writes of the store's files (the project's one rule, `atomic_files`): durable, each
# file flushed to disk before it is moved into place
tmp_name = temporary_beside
