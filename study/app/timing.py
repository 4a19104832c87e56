"""Optional timestamps of a click's path through the server, for benchmarks/speed/bench_multiserver.py.

With `$PECAN_STUDY_TIMING` set to a file path, `mark(event, **fields)` appends one JSON line
{"t": Unix epoch ms, "ev": event, "pid": process id, "who": the participant, "cpu_ms": the
script thread's CPU ms since its run started, ...fields} to it (one write per line, so
several server processes can share the file); unset, it does nothing. Epoch ms on one machine
line up with the browser's `performance.timeOrigin + performance.now()`. This module does not
import streamlit.
"""

from __future__ import annotations

import json
import os
import threading
import time
from typing import Any

ENV = "PECAN_STUDY_TIMING"
_LOCK = threading.Lock()
_WHO = threading.local()  # the script run's participant (a prefix of the token), set by `begin`


def begin(who: str) -> None:
    """Name the participant of this thread's script run in every later mark (and mark "run_start")."""
    _WHO.who = who
    _WHO.cpu0 = time.thread_time()
    mark("run_start")


def enabled() -> bool:
    """True if `$PECAN_STUDY_TIMING` names a file to write to."""
    return bool(os.environ.get(ENV))


def mark(event: str, **fields: Any) -> None:
    """Append `event` with the current time (epoch ms) and `fields` (JSON-able) to the timing file."""
    where = os.environ.get(ENV)
    if not where:
        return
    cpu0 = getattr(_WHO, "cpu0", None)  # this thread's CPU ms since its run started
    line = json.dumps({"t": time.time() * 1000.0, "ev": event, "pid": os.getpid(), "who": getattr(_WHO, "who", None),
                       "cpu_ms": None if cpu0 is None else (time.thread_time() - cpu0) * 1000.0, **fields},
                      default=str) + "\n"
    with _LOCK, open(where, "a", encoding="utf-8") as f:
        f.write(line)
