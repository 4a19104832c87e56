"""Animations for the pages: rendered through the resources' renderer in a worker process
(`study.app.workers`: one session's rendering never waits for another's), cached, failures shown."""

from __future__ import annotations

import functools
import hashlib
from typing import Any, Callable, Optional

import numpy as np
import streamlit as st

from study.app import workers

_CACHE_MAX = 256
_cache: dict[str, bytes] = {}


def _key(kind: str, states: np.ndarray, task: str, render: object) -> str:
    """Cache key: the clip's states, task and the renderer that draws it."""
    arr = np.ascontiguousarray(np.asarray(states, dtype=np.float64))
    return f"{kind}:{task}:{id(render)}:{hashlib.sha1(arr.tobytes()).hexdigest()}"


def _cached(key: str, make: Callable[[], bytes]) -> bytes:
    """The clip under `key`, made on first use (oldest clips are dropped beyond _CACHE_MAX)."""
    if key not in _cache:
        _cache[key] = make()
        if len(_cache) > _CACHE_MAX:
            _cache.pop(next(iter(_cache)))
    return _cache[key]


MAX_CLIP_S = 8.0  # a clip plays at most this long (a longer trajectory plays faster)
MIN_SPEEDUP = 2.0  # the renderer's default: twice real time


def clip_speedup(n_states: int, dt: float, max_s: float = MAX_CLIP_S) -> float:
    """How many times faster than real time a trajectory of `n_states` states `dt` s apart plays
    so the clip lasts at most `max_s` s (never slower than MIN_SPEEDUP)."""
    duration = max(0, int(n_states) - 1) * float(dt)
    return max(MIN_SPEEDUP, duration / max_s)


def driving_gif(res: Any, states: np.ndarray, task: str) -> bytes:
    """GIF of a driving trajectory, at most MAX_CLIP_S long, without the per-frame overlay of the
    current speed and gap (the pages write the maximum speed and minimum gap beside each clip:
    the values targets are stated in). ValueError from the renderer propagates."""

    def make() -> bytes:
        if res.render is None:
            from study.envs.driving import render_trajectory

            return workers.call(functools.partial(render_trajectory, fmt="gif", hud=False,
                                                  speedup=clip_speedup(len(states), res.dt)), states, task, res.dt)
        return workers.call(res.render, states, task, res.dt)

    return _cached(_key("drive", states, task, res.render), make)


def robot_gif(res: Any, path: np.ndarray, task: str) -> bytes:
    """GIF of a robot joint path (rendered in a worker with its own pybullet scene)."""

    def make() -> bytes:
        if res.render is None:
            from study.envs.robot import render_path

            return workers.call(functools.partial(render_path, fmt="gif"), path, task)
        return workers.call(res.render, path, task)

    return _cached(_key("robot", path, task, res.render), make)


def show(make: Callable[[], bytes], caption: str, eng: Optional[Any] = None, width: Optional[int] = None) -> None:
    """Show an animation; a rendering failure gives a message on the page and an event."""
    try:
        data = make()
    except Exception as exc:  # the renderer refuses implausible states with ValueError
        st.warning(f"{caption}: the animation could not be shown ({exc}). Your answer was recorded.")
        if eng is not None:
            eng.log("error", f"rendering failed: {exc}", reason="render", caption=caption)
        return
    if width:
        st.image(data, caption=caption, width=width)
    else:
        st.image(data, caption=caption)
