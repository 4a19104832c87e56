"""The browser's clock on the participant pages: a small local Streamlit component
(`clock_frontend/index.html`, no network) that measures when the page's stimulus is on screen and
when the participant pressed, with the browser's `performance.now()`.

`square(...)` is the canonical square itself (responsive SVG, keyboard-operable) and returns the
picked point with both times; `timer(...)` is invisible and times presses on the page's buttons
(Preview / Execute, "I prefer A / B"). Times are `performance.timeOrigin + performance.now()`:
Unix epoch milliseconds on the participant's computer (not the server's clock), so only their
difference, the decision time, is compared with anything. A value belongs to one `page` (target
and attempt number): a value of an earlier page is ignored.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import streamlit.components.v1 as components

FRONTEND = Path(__file__).with_name("clock_frontend")
_component = components.declare_component("browser_clock", path=str(FRONTEND))

BrowserTimes = tuple[Optional[float], Optional[float]]


def page_id(target_id: int, n: int) -> str:
    """The stimulus a value belongs to: the n-th attempt page of a target."""
    return f"{target_id}:{n}"


def _ms(x: Any) -> Optional[float]:
    """A finite, positive millisecond time, else None (a page may send null or junk)."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    return float(x) if math.isfinite(x) and x > 0 else None


def times(value: Any, page: str) -> Optional[BrowserTimes]:
    """(shown_ms, acted_ms) of a component value for `page`, or None if it belongs to another page
    or has no press time; a stimulus time after the press is dropped (None) rather than trusted."""
    if not isinstance(value, Mapping) or value.get("page") != page:
        return None
    shown, acted = _ms(value.get("shown_ms")), _ms(value.get("acted_ms"))
    if acted is None:
        return None
    if shown is not None and shown > acted:
        shown = None
    return (shown, acted)


def picked(value: Any, page: str) -> Optional[tuple[float, float]]:
    """The (zx, zy) a square value of `page` carries, or None."""
    if not isinstance(value, Mapping) or value.get("page") != page:
        return None
    z = value.get("z")
    try:
        zx, zy = float(z[0]), float(z[1])
    except (TypeError, ValueError, IndexError, KeyError):
        return None
    return (zx, zy) if math.isfinite(zx) and math.isfinite(zy) else None


def square(key: str, page: str, previous: Sequence[tuple[float, float]], earlier: Sequence[tuple[float, float]] = (),
           *, grid: int, axes: Optional[Mapping[str, Mapping[str, str]]] = None,
           corner_labels: Optional[Mapping[str, str]] = None, help: str = "") -> Any:
    """Draw the square (its last value, or None): `previous` clicks numbered, `earlier` targets'
    clicks grey, `axes` {"x"/"y": {"low", "high", "name"}} written along the edges, `corner_labels`
    {"tl", "tr", "bl", "br"} at the corners; clicks snap to a `grid` × `grid` lattice."""
    return _component(mode="square", page=page, previous=[list(map(float, p)) for p in previous],
                      earlier=[list(map(float, p)) for p in earlier], grid=int(grid), axes=dict(axes or {}),
                      corner_labels=dict(corner_labels or {}), help=help, key=key, default=None)


def timer(key: str, page: str, buttons: Sequence[str]) -> Any:
    """The invisible timer of a page whose actions are the buttons labelled `buttons` (its value)."""
    return _component(mode="timer", page=page, buttons=list(buttons), key=key, default=None)
