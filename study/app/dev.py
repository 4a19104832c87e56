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
from study.app import workers
from study.engine import Resources, ResourcesFor

ENV = "PECAN_STUDY_RESOURCES"
ROOT = Path(__file__).resolve().parents[2]
_CACHE: dict[tuple[str, str, str], Resources] = {}
_WRAPPED: dict[int, tuple[Resources, Resources]] = {}  # id(loaded) -> (loaded, offloaded copy)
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
        workers.register_path_module(module)  # its functions may run in worker processes
    else:
        module = importlib.import_module(where)
    fn = getattr(module, name, None)
    if not callable(fn):
        raise ValueError(f"{ENV}: {where} has no function {name!r}")
    return fn


def _real(protocol: Any, code: str) -> Resources:
    """The study's models; a missing driving model is trained in a worker process first (the
    model store makes one server train it while the others wait)."""
    if protocol.domain != "robot" and not models.cached_driving_model_is_current(models.driving_model_path()):
        workers.call(models.ensure_driving_model)
    return models.load_resources(protocol, code)


def resources_for(protocol: Any, code: str) -> Resources:
    """The app's `ResourcesFor`: the loader of `PECAN_STUDY_RESOURCES` if set, else the real
    models; robot measures and backends run in worker processes (`study.app.workers.offload`:
    the same object comes back while the loaded resources are the same)."""
    spec = os.environ.get(ENV)
    if not spec:
        return _offloaded(_real(protocol, code))
    key = (spec, protocol.domain, code if protocol.domain == "robot" else "")
    with _LOCK:
        if key not in _CACHE:
            _CACHE[key] = _import(spec)(protocol, code)
        raw = _CACHE[key]
    return _offloaded(raw)


def _offloaded(raw: Resources) -> Resources:
    with _LOCK:
        hit = _WRAPPED.get(id(raw))
        if hit is not None and hit[0] is raw:
            return hit[1]
        wrapped = workers.offload(raw)
        _WRAPPED[id(raw)] = (raw, wrapped)
        return wrapped


def dry_run() -> bool:
    """Whether the app serves a named loader instead of the real models."""
    return bool(os.environ.get(ENV))


def forget(code: str) -> int:
    """Drop what was served for participant `code` (their data were erased); how many entries."""
    with _LOCK:
        keys = [k for k in _CACHE if k[2] == code]
        for k in keys:
            del _CACHE[k]
        _WRAPPED.clear()
    return len(keys)


def clear_cache() -> None:
    """Forget the resources served (tests; after retraining)."""
    with _LOCK:
        _CACHE.clear()
        _WRAPPED.clear()
    models.clear_cache()
