"""Helper run in a spawned process by test_models_store.py (not a test module).

Run with `runpy.run_path(this file, init_globals={"STORE": dir, "GO": file, "OUT": file})`:
waits for GO to exist (so the processes ask at the same moment), then asks the model store for
the model "demo": whoever builds it sleeps 1 s, appends its pid to STORE/trainings.txt and writes
random bytes (so two builds could never be told apart by content). Each process then reads the
model under the shared lock and writes the SHA-256 of the bytes it loaded to OUT.
"""

import hashlib
import os
import time
from pathlib import Path

os.environ["PECAN_STUDY_MODELS_DIR"] = STORE  # noqa: F821 (given by init_globals)

from study.models import store  # noqa: E402

model = Path(STORE) / "demo.bin"  # noqa: F821


def build() -> None:
    time.sleep(1.0)
    with open(Path(STORE) / "trainings.txt", "a") as f:  # noqa: F821
        f.write(f"{os.getpid()}\n")
    store.write_atomic(model, lambda tmp: tmp.write_bytes(os.urandom(1 << 16)))


while not Path(GO).exists():  # noqa: F821
    time.sleep(0.005)
store.ensure("demo", model.is_file, build)
with store.locked("demo", shared=True):
    digest = hashlib.sha256(model.read_bytes()).hexdigest()
Path(OUT).write_text(digest)  # noqa: F821
