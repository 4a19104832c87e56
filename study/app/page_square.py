"""PECAN with a 2D canonical space (driving): click the square, watch both tasks."""

from __future__ import annotations

import datetime as dt
from typing import Any, Optional

import numpy as np
import streamlit as st
import streamlit.components.v1 as components

from study.app import browser_clock, media, results, timing
from study.app.square import GRID, axis_hints
from study.engine import EngineError, SessionEngine, Step

CORNERS = (((-1.0, 1.0), "tl", "top left"), ((1.0, 1.0), "tr", "top right"),
           ((-1.0, -1.0), "bl", "bottom left"), ((1.0, -1.0), "br", "bottom right"))
CORNER_NAMES = {z: name for z, _, name in CORNERS}
CORNER_MARKS = {mark: mark.upper() for _, mark, _ in CORNERS}
SQUARE_HELP = ("Click a point, or use the arrow keys (Shift: bigger steps) and press Enter. The edges show "
               "how the corners behave on average over both tasks.")


def click_key(eng: SessionEngine, target_id: int, n: int) -> str:
    """Action key of the n-th click on a target: a repeated event of the same page records once."""
    return f"s{eng.session_id}:t{target_id}:n{n}:click"


def square_key(target_id: int) -> str:
    """Session-state key of a target's square (one component per target; its value names its page)."""
    return f"sq-{target_id}"


SHOWN = "square_shown"  # session-state key: (target id, click number) of the square this view drew last


def stale_click(eng: SessionEngine, step: Step) -> bool:
    """A click on a square this view drew before another window moved the session on (finished
    the target, or clicked it, so the page would now draw another square) arrives in the next run.
    It is sent with the target and click number it was made on: refused by the engine as stale if
    the target ended, or if the other window's click holds the same key at another point (the
    duplicate rule, `study.engine.duplicates`; the page does not compare again); either way the page
    shows "this session continues in another window" above the current step and nothing of this
    click is recorded. (A click on the still-current target under a new key is recorded as usual.)
    True if it recorded this click (the caller reads the step again)."""
    shown = st.session_state.get(SHOWN)
    t = step.target
    if not shown or (t is not None and t.target_id == shown[0] and len(t.history) == shown[1]):
        return False
    target_id, n = st.session_state.pop(SHOWN)
    key, page, n_key = square_key(target_id), browser_clock.page_id(target_id, n), f"sq-{target_id}-{n}"
    z, times = _picked(key, page, n_key)
    if z is None or st.session_state.get(f"{n_key}-done"):
        return False
    st.session_state[f"{n_key}-done"] = True
    try:
        result = eng.click(z, action_key=click_key(eng, target_id, n), target_id=target_id, browser_times=times)
    except EngineError as exc:
        if not results.refused_as_stale(exc):
            raise
        return False
    if t is not None and t.target_id == target_id:
        results.remember(t, result)
    return not result.duplicate


def corner_caption(eng: SessionEngine, task: str, style: tuple[float, ...]) -> str:
    """A corner clip's caption with the style targets are stated in, e.g.
    "Highway: max speed 81 km/h, min gap 12 ft" (the task's name alone if it was not measured)."""
    name = eng.domain.task_name(task)
    if len(style) != len(eng.domain.dims):
        return f"{name}: not measured"
    return f"{name}: " + ", ".join(f"{d.short} {d.format(v)}" for d, v in zip(eng.domain.dims, style))


def corners(eng: SessionEngine, step: Step) -> None:
    """The behaviours at the four corners of the square, in both tasks, each clip captioned with
    its maximum speed and minimum gap."""
    data = eng.corners(step.method)
    media.prefetch_driving(eng.resources, [(states, task) for z, _, _ in CORNERS for task, (states, _) in data[z].items()])
    for z, mark, name in CORNERS:
        st.markdown(f"*Corner {name}* ({mark.upper()})")
        cols = st.columns(len(data[z]))
        for col, (task, (states, style)) in zip(cols, data[z].items()):
            with col:
                media.show(lambda s=states, t=task: media.driving_gif(eng.resources, s, t),
                           corner_caption(eng, task, style), eng)


def _axes(eng: SessionEngine, step: Step) -> dict[str, dict[str, str]]:
    """The square's axis hints from the corners (none if the corners cannot be measured)."""
    try:
        data = eng.corners(step.method)
    except EngineError:
        return {}
    return axis_hints(eng.domain, {z: [style for _, style in by_task.values()] for z, by_task in data.items()})


def _picked(key: str, page: str, n_key: str) -> tuple[Optional[tuple[float, float]], Optional[browser_clock.BrowserTimes]]:
    """The point clicked on this page and its browser times (tests inject a point under
    `n_key` + "-inject": a custom component cannot be clicked in AppTest)."""
    value: Any = st.session_state.get(key)
    z = browser_clock.picked(value, page)
    if z is not None:
        return z, browser_clock.times(value, page)
    return st.session_state.pop(f"{n_key}-inject", None), None


PHONE_MAX_PX = 640  # narrower than this, the square and the result are stacked (Streamlit's columns)
RESULT_ANCHOR = "pecan-result"


def scroll_to_result(target_id: int, n: int) -> None:
    """On a narrow screen (the columns stacked: the result below the square, below the fold),
    scroll the result just produced into view; on a wide one it is already beside the square.
    A zero-height script frame of this run (same origin as the page) finds the anchor."""
    st.markdown(f"<div id='{RESULT_ANCHOR}-{target_id}-{n}'></div>", unsafe_allow_html=True)
    script = f"""<script>
      const doc = window.parent.document, id = "{RESULT_ANCHOR}-{target_id}-{n}";
      function go(tries) {{
        const el = doc.getElementById(id);
        if (el && window.parent.innerWidth < {PHONE_MAX_PX}) {{ el.scrollIntoView({{block: "start"}}); return; }}
        if (!el && tries > 0) setTimeout(() => go(tries - 1), 100);
      }}
      go(50);
    </script>"""
    components.html(script, height=0)


def render(eng: SessionEngine, step: Step, shown_at: dt.datetime) -> Step:
    """The square page of `step`; handles a click that arrived with this run first. Returns the
    step as of the end of the run (read again after a click, else `step`), for the page's header:
    one read of the session fewer per click."""
    t = step.target
    now = step
    n = len(t.history)
    key, page, n_key = square_key(t.target_id), browser_clock.page_id(t.target_id, n), f"sq-{t.target_id}-{n}"
    # the click arrives as the component's value: handle it before drawing, so the page shows the
    # new dot and the result in this same run (one script run per click)
    z, times = _picked(key, page, n_key)
    clicked = False  # a click handled in this run: its result is scrolled into view on a phone
    if z is not None and not st.session_state.get(f"{n_key}-done"):
        st.session_state[f"{n_key}-done"] = True
        try:
            result = eng.click(z, action_key=click_key(eng, t.target_id, n), shown_at=shown_at, target_id=t.target_id,
                               browser_times=times)
        except EngineError as exc:
            if results.refused_as_stale(exc):
                st.rerun()  # the current step, with the notice
            if exc.retry:  # nothing was saved (e.g. disk full): the same click may be sent again
                st.session_state.pop(f"{n_key}-done", None)
            raise
        timing.mark("clicked", n=n)
        results.remember(t, result)
        if result.target_status != "open":
            st.rerun()  # the ended page
        now = eng.step()
        t = now.target
        n = len(t.history)
        page = browser_clock.page_id(t.target_id, n)
        clicked = True
    left, right = st.columns([1, 1.2])
    with left:
        st.session_state[SHOWN] = (t.target_id, n)
        browser_clock.square(key, page, [(a.latent[0], a.latent[1]) for a in t.history],
                             [(a.latent[0], a.latent[1]) for a in t.earlier], grid=GRID, axes=_axes(eng, step),
                             corner_labels=CORNER_MARKS, help=SQUARE_HELP)
        if t.earlier:
            st.caption("Grey dots: your clicks for the earlier targets.")
    with right:
        if clicked:
            scroll_to_result(t.target_id, n)
        last = results.current(t.target_id) or results.restored(eng, t, step.method)
        if not t.history:
            st.markdown("**What the corners of the square do**")
            corners(eng, step)
        elif last is not None:
            results.show_driving(eng, last.trajectories, last.outcomes, f"Your click {last.number}", t.style, t.tolerance)
        else:
            st.markdown(f"**Your click {t.history[-1].number}**")
            for o in t.history[-1].outcomes:
                st.markdown(results.outcome_text(eng.domain, o, t.style, t.tolerance))
    if t.history and st.toggle("Show the corners' behaviours again", key=f"corners-{t.target_id}"):
        corners(eng, step)  # only rendered on request: keeps each click's page light
    return now
