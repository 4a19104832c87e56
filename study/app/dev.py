"""Where the app's session resources come from: the real models, or (dry runs) a loader you name.

By default the app loads the study's trained models (`study.models.load_resources`, cached per
process). For a dry run without trained models, name another loader in `PECAN_STUDY_RESOURCES` as
`path/to/file.py:function` (or `package.module:function`), a `(protocol, participant code) ->
resources` function; the app then serves whatever it returns, cached per (domain, code). The
tests' tiny fakes are one: `PECAN_STUDY_RESOURCES=tests/study/fakes.py:app_resources make app`.
Never use it for a real session.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
import threading
from pathlib import Path
from typing import Any

from study import models
from study.engine import Resources, ResourcesFor

ENV = "PECAN_STUDY_RESOURCES"
ROOT = Path(__file__).resolve().parents[2]
_CACHE: dict[tuple[str, str, str], Resources] = {}
_LOCK = threading.Lock()


def _import(spec: str) -> ResourcesFor:
    """The function named by `file.py:function` or `module:function` (ValueError if not found)."""
    where, _, name = spec.rpartition(":")
    if not where or not name:
        raise ValueError(f"{ENV} must be 'path/to/file.py:function' or 'module:function', got {spec!r}")
    if where.endswith(".py"):
        path = Path(where) if Path(where).is_absolute() else ROOT / where
        mod_spec = importlib.util.spec_from_file_location(f"pecan_dev_resources_{path.stem}", path)
        if mod_spec is None or not path.is_file():
            raise ValueError(f"{ENV}: no such file {path}")
        module = importlib.util.module_from_spec(mod_spec)
        sys.modules[mod_spec.name] = module  # dataclasses look their module up while it loads
        mod_spec.loader.exec_module(module)
    else:
        module = importlib.import_module(where)
    fn = getattr(module, name, None)
    if not callable(fn):
        raise ValueError(f"{ENV}: {where} has no function {name!r}")
    return fn


def resources_for(protocol: Any, code: str) -> Resources:
    """The app's `ResourcesFor`: the loader of `PECAN_STUDY_RESOURCES` if set, else the real models."""
    spec = os.environ.get(ENV)
    if not spec:
        return models.load_resources(protocol, code)
    key = (spec, protocol.domain, code if protocol.domain == "robot" else "")
    with _LOCK:
        if key not in _CACHE:
            _CACHE[key] = _import(spec)(protocol, code)
        return _CACHE[key]


def dry_run() -> bool:
    """Whether the app serves a named loader instead of the real models."""
    return bool(os.environ.get(ENV))


def forget(code: str) -> int:
    """Drop what was served for participant `code` (their data were erased); how many entries."""
    with _LOCK:
        keys = [k for k in _CACHE if k[2] == code]
        for k in keys:
            del _CACHE[k]
    return len(keys)


def clear_cache() -> None:
    """Forget the resources served (tests; after retraining)."""
    with _LOCK:
        _CACHE.clear()
    models.clear_cache()
