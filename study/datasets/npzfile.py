"""Data-set files as `.npz` archives (no pickles): an atomic write and a checked read, shared by
the driving and the platforms data sets."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from atomic_files import write_atomic


def write_npz_atomic(path: str | os.PathLike, arrays: dict[str, Any]) -> Path:
    """Write `arrays` to `path` compressed, through a temporary file renamed into place (a crash
    leaves the old file or none, never half of one)."""
    def save(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    return write_atomic(path, save, fsync=False)


def read_npz(path: str | os.PathLike, keys: tuple[str, ...], kind: str) -> dict[str, np.ndarray]:
    """The arrays `keys` of the `kind` data-set file `path`, with its format version checked by the
    caller. FileNotFoundError for a missing file; ValueError naming the file for one that is not
    a readable archive or lacks a key."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such {kind} data-set file")
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path}: not a readable .npz {kind} data set (not a zip archive)")
    try:
        with np.load(path, allow_pickle=False) as npz:
            missing = [k for k in keys if k not in npz.files]
            arrays = {k: npz[k] for k in keys if k in npz.files}
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable .npz {kind} data set ({exc})") from None
    if missing:
        raise ValueError(f"{path}: not a {kind} data set (missing {missing})")
    return arrays
