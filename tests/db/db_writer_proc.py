"""Helper process for the concurrency and crash tests (not a test module).

usage: python db_writer_proc.py URL TARGET_ID N WORKER [GO_FILE]
Waits for GO_FILE to exist (so all writers start together), then records N attempts on the
target (N = 0: until killed) and prints each acknowledged attempt id on its own line.
"""

from __future__ import annotations

import itertools
import sys
import time
from pathlib import Path

from db.models import utcnow
from db.recording import record_attempt
from db.values import Attempt, Outcome
from db.session import make_engine


def main() -> None:
    url, target_id, n, worker = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    go = Path(sys.argv[5]) if len(sys.argv) > 5 else None
    engine = make_engine(url)
    while go is not None and not go.exists():
        time.sleep(0.005)
    counter = itertools.count() if n == 0 else range(n)
    for i in counter:
        rec = record_attempt(engine, target_id, Attempt(
            kind="click", is_real=True, latent=(i / 1000.0, -0.5),
            outcomes=(Outcome(task="highway", style=(70.0, 20.0), error=1.0, within=True),),
            action_key=f"{worker}-{i}", decision_time_ms=float(i),
        ), now=utcnow())
        print(rec.attempt.id, flush=True)


if __name__ == "__main__":
    main()
