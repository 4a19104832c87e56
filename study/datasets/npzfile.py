"""Data-set files as `.npz` archives (no pickles): an atomic write, a checked read and the cache
rule (`read_cache`, `load_or_build`), shared by the driving and the platforms data sets.

The cache rule, one definition (issue 36 item 4): a data-set file is reused when it is readable
and was made by the current generator version with the seed asked for; otherwise it is rebuilt
and written in its place."""

from __future__ import annotations

import logging
import os
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np

from atomic_files import write_atomic


class Generated(Protocol):
    """What the cache rule reads of a data set: the seed and the generator version it was made with."""

    seed: int
    generator_version: str


D = TypeVar("D", bound=Generated)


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


def read_cache(path: str | os.PathLike, load: Callable[[Path], D], seed: int,
               generator_version: str) -> tuple[D | None, str]:
    """(the data set cached at `path`, "") if `load` reads it and it was made by `generator_version`
    with `seed`; else (None, why it must be rebuilt): the read's ValueError message, or "<path> was
    made by generator G with seed S (now G', seed S')"; (None, "") when there is no file."""
    path = Path(path)
    if not path.is_file():
        return None, ""
    try:
        ds = load(path)
    except ValueError as exc:
        return None, str(exc)
    if ds.seed == seed and ds.generator_version == generator_version:
        return ds, ""
    return None, (f"{path} was made by generator {ds.generator_version} with seed {ds.seed} "
                  f"(now {generator_version}, seed {seed})")


def load_or_build(path: str | os.PathLike, load: Callable[[Path], D], build: Callable[[], D],
                  save: Callable[[D, Path], object], seed: int, generator_version: str,
                  log: logging.Logger) -> D:
    """The data set cached at `path` (`read_cache`), or `build()` written there with `save` when
    the file is missing, unreadable, from another generator version or another seed (the reason
    logged as a warning on `log`, "...; rebuilding")."""
    path = Path(path)
    ds, why = read_cache(path, load, seed, generator_version)
    if ds is not None:
        return ds
    if why:
        log.warning("%s; rebuilding", why)
    ds = build()
    save(ds, path)
    return ds
