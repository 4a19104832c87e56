"""Per-file cache of the benchmark analysis, keyed by the file's content and the analysis code.

A result file's tests depend only on its bytes, its name (the comparison) and the code that tests
it, so its `MetricResult`s are kept as a pickle named by the SHA-256 of those three (`cache_key`).
A changed file, a renamed file, or any change to the analysis modules or the statistics libraries'
versions gives another key, so nothing stale is read. Writes go to a temporary file in the cache
directory and are renamed into place (atomic on POSIX), so concurrent reports never read a half
written entry; an unreadable entry is recomputed. Old entries are never deleted by the report:
the directory can be removed at any time.
"""

from __future__ import annotations

import hashlib
import os
import pickle
from importlib import metadata
from pathlib import Path

from atomic_files import write_atomic

ENV_VAR = "PECAN_ANALYSIS_CACHE"
# the modules whose code decides a file's analysis (their source is part of every key)
_CODE = ("benchmark.py", "benchmark_cache.py", "benchmark_tests.py", "group_tests.py", "stats.py", "paired.py")
_LIBS = ("numpy", "pandas", "scipy", "pingouin", "statsmodels")
_code_hash: str | None = None


def code_hash() -> str:
    """SHA-256 of the analysis modules' source and the statistics libraries' versions."""
    global _code_hash
    if _code_hash is None:
        h = hashlib.sha256()
        here = Path(__file__).resolve().parent
        for name in _CODE:
            h.update(name.encode() + b"\0" + (here / name).read_bytes() + b"\0")
        for lib in _LIBS:
            try:
                h.update(f"{lib}={metadata.version(lib)}\0".encode())
            except metadata.PackageNotFoundError:
                h.update(f"{lib}=?\0".encode())
        _code_hash = h.hexdigest()
    return _code_hash


def cache_key(path: Path) -> str:
    """The key of `path`'s analysis: its name, its content and `code_hash()`."""
    h = hashlib.sha256(code_hash().encode())
    h.update(path.name.encode() + b"\0")
    h.update(path.read_bytes())
    return h.hexdigest()


def resolve_cache_dir(cache_dir: str | Path | None) -> Path | None:
    """`cache_dir`, else $PECAN_ANALYSIS_CACHE, else None (no cache)."""
    if cache_dir is not None:
        return Path(cache_dir)
    env = os.environ.get(ENV_VAR)
    return Path(env) if env else None


def _load(entry: Path) -> tuple | None:
    try:
        with open(entry, "rb") as f:
            value = pickle.load(f)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError, TypeError, ValueError):
        return None
    return value if isinstance(value, tuple) and len(value) == 3 else None


def _store(directory: Path, entry: Path, value: tuple) -> None:
    def dump(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            pickle.dump(value, f, protocol=pickle.HIGHEST_PROTOCOL)

    write_atomic(entry, dump, fsync=False)  # `entry` lies in `directory`


def analyse_file(path: Path) -> tuple[bool, list, list[str]]:
    """(file used, its MetricResults, notes) computed afresh."""
    from analysis.benchmark import analyse_frame, read_result_file

    data, notes = read_result_file(path)
    if data is None:
        return False, [], notes
    return True, analyse_frame(data, notes), notes


def analyse_files(paths: list[Path], cache_dir: str | Path | None = None) -> tuple[list[str], list, list[str]]:
    """(files used, every MetricResult, notes) of `paths`, each file's part from the cache when
    its key is there."""
    directory = resolve_cache_dir(cache_dir)
    files, results, notes = [], [], []
    for path in paths:
        value = None
        if directory is not None:
            entry = directory / f"{cache_key(path)}.pkl"
            value = _load(entry) if entry.is_file() else None
        if value is None:
            value = analyse_file(path)
            if directory is not None:
                try:
                    _store(directory, entry, value)
                except OSError as exc:  # a read-only or full cache costs speed, never the report
                    notes.append(f"analysis cache {directory} not written ({exc.strerror or exc})")
        used, file_results, file_notes = value
        if used:
            files.append(path.name)
        results += file_results
        notes += file_notes
    return files, results, notes
