"""The per-process cache of loaded resources: one copy of each model set, shared by sessions.

Keys: ("robot", participant code) or ("driving", APReL feature map); every driving and follow-up
participant shares the driving model. Streamlit serves sessions in threads: each key has its own
lock, so loading (or first training) one participant's models never holds up another's. Across
processes and servers, the model store's file locks (`study.models.store`) make one process train
a model while the others wait for it and load the same files.
"""

from __future__ import annotations

import threading
from typing import Any

from study.engine.resources import Resources
from study.models.loading import load_driving_resources, load_robot_resources

_CACHE: dict[tuple[str, str], Resources] = {}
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
        if key in _CACHE:
            return _CACHE[key]
    with _key_lock(key):  # one load per key; other keys load meanwhile
        with _LOCK:
            if key in _CACHE:
                return _CACHE[key]
        loaded = load_robot_resources(code) if protocol.domain == "robot" else load_driving_resources(features)
        with _LOCK:
            _CACHE[key] = loaded
        return loaded


def forget_robot(code: str) -> bool:
    """Drop participant `code`'s robot resources (after their models were retrained or erased);
    True if some were loaded."""
    with _LOCK:
        return _CACHE.pop(("robot", code), None) is not None


def clear_cache() -> None:
    """Forget loaded resources (after retraining, or in tests)."""
    with _LOCK:
        _CACHE.clear()
