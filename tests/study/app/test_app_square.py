"""The canonical square: axis hints from the corners' styles, the browser component's values."""

from __future__ import annotations

import math

import pytest

from study.app import browser_clock
from study.app.square import axis_hints
from study.domain import DOMAINS

DRIVING = DOMAINS["driving"]


def _corners(speed_x: bool) -> dict:
    """Corner styles (km/h, ft) in two tasks: speed grows along x (gap along y), or the reverse."""
    out = {}
    for zx in (-1.0, 1.0):
        for zy in (-1.0, 1.0):
            a, b = (zx, zy) if speed_x else (zy, zx)
            speed, gap = 70 + 15 * a, 20 + 8 * b
            out[(zx, zy)] = [(speed, gap), (speed + 2, gap - 2)]
    return out


def test_axis_hints_name_the_dimension_changing_along_each_axis_with_its_values() -> None:
    hints = axis_hints(DRIVING, _corners(speed_x=True))
    # x: mean over the left corners and both tasks (55, 57, 55, 57 km/h) -> 56 km/h, right 86
    assert hints["x"] == {"low": "56 km/h", "high": "86 km/h", "name": "max speed"}
    assert hints["y"] == {"low": "11 ft", "high": "27 ft", "name": "min gap"}
    swapped = axis_hints(DRIVING, _corners(speed_x=False))
    assert swapped["x"]["name"] == "min gap" and swapped["y"]["name"] == "max speed"


def test_axis_hints_skip_an_axis_without_measured_corners() -> None:
    styles = {z: [()] for z in ((-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0))}
    assert axis_hints(DRIVING, styles) == {}


def test_component_values_belong_to_their_page() -> None:
    v = {"page": "7:2", "z": [0.5, -0.25], "shown_ms": 1.7e12, "acted_ms": 1.7e12 + 2000.0}
    assert browser_clock.picked(v, "7:2") == (0.5, -0.25)
    assert browser_clock.times(v, "7:2") == (1.7e12, 1.7e12 + 2000.0)
    assert browser_clock.picked(v, "7:3") is None and browser_clock.times(v, "7:3") is None  # an earlier page's value
    assert browser_clock.picked({"page": "7:2", "z": ["bad", 1]}, "7:2") is None
    assert browser_clock.picked(None, "7:2") is None
    # a stimulus time after the press, or none at all: only the press is kept (the server's time is used)
    assert browser_clock.times(dict(v, shown_ms=1.8e12), "7:2") == (None, 1.7e12 + 2000.0)
    assert browser_clock.times(dict(v, shown_ms=None), "7:2") == (None, 1.7e12 + 2000.0)
    assert browser_clock.times(dict(v, acted_ms=math.nan), "7:2") is None
    assert browser_clock.times(dict(v, acted_ms=True), "7:2") is None


@pytest.mark.parametrize("grid", [51])
def test_frontend_is_local_and_snaps_to_the_grid(grid: int) -> None:
    html = (browser_clock.FRONTEND / "index.html").read_text()
    assert "http" not in html.replace("http://www.w3.org/2000/svg", "")  # no network: nothing fetched
    assert "performance.timeOrigin + performance.now()" in html and "args.grid - 1" in html
