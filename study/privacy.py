"""Erasing a participant's files: what "delete data" must remove besides the database rows.

A participant's trained robot models (`<models dir>/robot/<code>/`: `pecan.pt`, `segma.pt`,
`meta.json`, temporary files) were trained on their own demonstrations; re-registering the code
would silently reuse them. `erase_participant_files` removes that folder, any further files
the caller names (their robot data set written by `pecan-study data robot --out`, imported Pour
Coffee recordings) and this process's in-memory entries derived from them (the loaded models of
`study.models`, the rendered animations of `study.app.media` when the app is running).

The database rows are removed by `db.enrollment.delete_participant`; call both (the CLI command
`participants delete` does). The code is validated first (`db.validation.participant_code`), so a
code can never name a folder outside `<models dir>/robot/`.
"""

from __future__ import annotations

import shutil
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from db import validation as v


@dataclass
class Erased:
    """What `erase_participant_files` removed: files and folders, and in-memory cache entries."""

    paths: list[Path] = field(default_factory=list)
    cache_entries: int = 0


def participant_model_dir(code: str, models_dir: Path) -> Path:
    """`<models_dir>/robot/<code>` for a valid code (ValueError otherwise)."""
    return Path(models_dir) / "robot" / v.participant_code(code)


def erase_participant_files(code: str, models_dir: str | Path,
                            extra_paths: Iterable[str | Path] = ()) -> Erased:
    """Remove participant `code`'s trained models under `models_dir`, every path in
    `extra_paths` (files or folders; missing ones are skipped) and the in-process caches built
    from them. Returns what was removed; OSError propagates when something cannot be removed
    (nothing is then reported as erased that is not)."""
    folder = participant_model_dir(code, Path(models_dir))
    robot_root = (Path(models_dir) / "robot").resolve()
    if folder.resolve().parent != robot_root:  # a symlinked code folder pointing elsewhere
        raise ValueError(f"{folder} does not lie in {robot_root}; remove it by hand")
    out = Erased()
    for path in [folder, *(Path(p) for p in extra_paths)]:
        if path.is_symlink() or path.is_file():
            path.unlink()
        elif path.is_dir():
            shutil.rmtree(path)
        else:
            continue
        out.paths.append(path)
    out.cache_entries = _forget_in_memory(code)
    return out


def _forget_in_memory(code: str) -> int:
    """Drop the loaded models of `code` and every rendered animation (the render cache cannot
    tell whose clip is whose; it is rebuilt on demand). Modules not imported are not loaded."""
    n = 0
    cache = sys.modules.get("study.models.cache")
    if cache is not None:  # the loaded models, kept under ("robot", code)
        n += cache.forget_robot(code)
    dev = sys.modules.get("study.app.dev")
    if dev is not None:  # resources the app's dry-run switch served for this code
        n += dev.forget(code)
    media = sys.modules.get("study.app.media")
    if media is not None:
        n += len(media._cache)
        media._cache.clear()
    return n
