"""The per-process cache of loaded resources: one copy of each model set, shared by sessions.

Keys: ("robot", participant code) or ("driving", APReL feature map); every driving and follow-up
participant shares the driving model. Streamlit serves sessions in threads: each key has its own
lock, so loading (or first training) one participant's models never holds up another's. Across
processes and servers, the model store's file locks (`study.models.store`) make one process train
a model while the others wait for it and load the same files; an entry is reloaded when its
sidecar on disk changed (models retrained by another server).
"""

from __future__ import annotations

import threading
from typing import Any

from study.engine.resources import Resources
from study.models.loading import load_driving_resources, load_robot_resources
from study.models.paths import driving_model_path, robot_model_dir, sidecar

_CACHE: dict[tuple[str, str], tuple[object, Resources]] = {}  # key -> (sidecar stamp, resources)
_KEY_LOCKS: dict[tuple[str, str], threading.Lock] = {}
_LOCK = threading.Lock()  # guards the two dicts only (held for microseconds)


def _key_lock(key: tuple[str, str]) -> threading.Lock:
    with _LOCK:
        return _KEY_LOCKS.setdefault(key, threading.Lock())


def load_resources(protocol: Any, code: str) -> Resources:
    """The engine's resources for `protocol` (a study.protocols.Protocol) and participant `code`,
    cached per process (driving: shared by every participant). A `study.engine.ResourcesFor`."""
    features = protocol.aprel.features if getattr(protocol, "aprel", None) else "linear"
    key = ("robot", code) if protocol.domain == "robot" else ("driving", features)
    with _LOCK:
        hit = _CACHE.get(key)
    if hit is not None and hit[0] == _stamp(key):
        return hit[1]
    with _key_lock(key):  # one load per key; other keys load meanwhile
        stamp = _stamp(key)
        with _LOCK:
            hit = _CACHE.get(key)
        if hit is not None and hit[0] == stamp:
            return hit[1]
        loaded = load_robot_resources(code) if protocol.domain == "robot" else load_driving_resources(features)
        with _LOCK:
            _CACHE[key] = (_stamp(key), loaded)  # after loading: a retrain on load is seen
        return loaded


def _stamp(key: tuple[str, str]) -> object:
    """The (mtime, size) of the key's sidecar (written last by a preparation); None if absent."""
    path = robot_model_dir(key[1]) / "meta.json" if key[0] == "robot" else sidecar(driving_model_path())
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_mtime_ns, st.st_size)


def forget_robot(code: str) -> bool:
    """Drop participant `code`'s robot resources (after their models were retrained or erased);
    True if some were loaded."""
    with _LOCK:
        return _CACHE.pop(("robot", code), None) is not None


def clear_cache() -> None:
    """Forget loaded resources (after retraining, or in tests)."""
    with _LOCK:
        _CACHE.clear()
