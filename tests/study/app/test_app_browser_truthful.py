"""Pages that cannot lie (issue 33 item 5) in Chromium (real server, fake models): the robot's
slider comes back where the clip shown was made after a reload, a click's result is scrolled into
view on a phone, and the query page shows the last recorded answer after a fast double-click."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from sqlalchemy import select

from db import models as m
from db import enrollment
from db.models import utcnow
from db.session import session_scope
from study.engine import SessionEngine
from study_browser_helpers import wait_for
from study_fakes import fake_driving_resources

# the fixtures and helpers of the browser page tests (the tests are not a package: loaded by path)
_spec = importlib.util.spec_from_file_location("pecan_browser_pages", Path(__file__).with_name("test_app_browser_pages.py"))
_pages = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_pages)
server, browser, pytestmark = _pages.server, _pages.browser, _pages.pytestmark
_participant, _square_box, _stimulus_on_screen = _pages._participant, _pages._square_box, _pages._stimulus_on_screen


def _slider_latents(engine) -> list:
    with session_scope(engine, read_only=True) as s:
        return [(a.kind, a.latent_1) for a in s.scalars(select(m.Attempt).order_by(m.Attempt.id))]


def _value(thumb) -> float:
    """The slider's position (Streamlit's slider is an <input type="range">)."""
    return float(thumb.input_value())


def test_the_slider_comes_back_where_the_preview_was_made(server, browser) -> None:
    engine, base = server
    _, token = _participant(engine, "robot")
    page = browser.new_page()
    page.goto(f"{base}/?token={token}")
    thumb = page.get_by_role("slider")
    thumb.wait_for(timeout=30000)
    thumb.focus()
    for _ in range(20):  # 20 steps of 0.01 to the left: -0.20
        thumb.press("ArrowLeft")
    for _ in range(100):
        if _value(thumb) == pytest.approx(-0.2):
            break
        page.wait_for_timeout(100)
    assert _value(thumb) == pytest.approx(-0.2), thumb.evaluate("e => e.outerHTML")
    page.get_by_role("button", name="Preview").click()
    page.get_by_text("Preview (simulation)").first.wait_for(timeout=30000)
    assert wait_for(lambda: _slider_latents(engine)) == [("preview", pytest.approx(-0.2))]
    page.reload()
    page.get_by_text("Preview (simulation)").first.wait_for(timeout=30000)  # the clip of -0.20 ...
    thumb = page.get_by_role("slider")
    assert _value(thumb) == pytest.approx(-0.2)  # ... and the slider at -0.20 (main: 0.00)
    page.get_by_role("button", name="Execute").click()
    rows = wait_for(lambda: len(_slider_latents(engine)) == 2 and _slider_latents(engine))
    assert rows[1] == ("slider", pytest.approx(-0.2))  # the real attempt runs the position previewed


def _in_view(page, text: str) -> bool:
    box = page.get_by_text(text).first.bounding_box()
    return box is not None and box["y"] >= 0 and box["y"] + box["height"] <= 740


def test_a_click_result_is_scrolled_into_view_on_a_phone(server, browser) -> None:
    engine, base = server
    _, token = _participant(engine, "driving", avoid_corners=True)
    page = browser.new_page(viewport={"width": 360, "height": 740})
    page.goto(f"{base}/?token={token}")
    _stimulus_on_screen(page, 8)
    box = _square_box(page)
    page.mouse.click(box["x"] + 0.5 * box["width"], box["y"] + 0.5 * box["height"])
    page.get_by_text("Your click 1").wait_for(timeout=30000)
    # the first task's line with its ✓/✗ on screen without scrolling (main: below the fold)
    wait_for(lambda: _in_view(page, "Highway: max speed"))


def _queries_participant(engine) -> tuple[SessionEngine, str]:
    for i in range(10):
        reg = enrollment.register_participant(engine, f"Q{i:02d}", "driving", now=utcnow())
        obs = SessionEngine.open(engine, reg.token, resources=fake_driving_resources())
        obs.accept_consent(); obs.finish_instructions()
        if obs.step().target.interface == "queries":
            return obs, reg.token
    raise AssertionError("no participant starting with the queries")


def test_a_fast_double_click_shows_the_last_recorded_answer(server, browser) -> None:
    engine, base = server
    obs, token = _queries_participant(engine)
    page = browser.new_page()
    page.goto(f"{base}/?token={token}")
    page.get_by_role("button", name="I prefer B").wait_for(timeout=120000)  # both clips rendered (a loaded machine)
    _stimulus_on_screen(page, 2)
    page.get_by_role("button", name="I prefer A").dblclick()
    wait_for(lambda: obs.step().target.history)
    page.wait_for_load_state("networkidle")
    page.get_by_text("Your previous answers").wait_for(timeout=60000)  # main: never, until a reload
    wait_for(lambda: page.locator("[data-testid='stStatusWidget']").count() == 0, 30)
    history = obs.step().target.history
    listed = page.locator("li", has_text="you preferred").count()  # "1. you preferred …": a list item
    assert listed == len(history) == 1, (listed, len(history))
    assert page.get_by_text(f"Attempts used: {len(history)} of").count() == 1
