"""PECAN with a 2D canonical space (driving): click the square, watch both tasks."""

from __future__ import annotations

import datetime as dt

import streamlit as st

from study.app import media, results
from study.app.square import picked_point, show_square
from study.engine import EngineError, SessionEngine, Step

CORNER_NAMES = {(-1.0, 1.0): "top left", (1.0, 1.0): "top right", (-1.0, -1.0): "bottom left", (1.0, -1.0): "bottom right"}


def click_key(eng: SessionEngine, target_id: int, n: int) -> str:
    """Action key of the n-th click on a target: a repeated event of the same page records once."""
    return f"s{eng.session_id}:t{target_id}:n{n}:click"


SHOWN = "square_shown"  # session-state key: (target id, chart key, clicks) of the square last drawn


def stale_click(eng: SessionEngine, step: Step) -> bool:
    """A click on a square this view drew before another window moved the session on (finished
    the target, or clicked it: the page would now draw another chart) arrives as that chart's
    state in the next run. It is sent with the target and click number it was made on: refused by
    the engine as stale if the target ended, or met by the other window's click under the same key;
    either way the page shows "this session continues in another window" above the current step
    and nothing of this click is recorded. (A click on the still-current target under a new key is
    recorded as usual.) True if it recorded this click (the caller reads the step again)."""
    shown = st.session_state.get(SHOWN)
    t = step.target
    if not shown or (t is not None and t.target_id == shown[0] and len(t.history) == shown[2]):
        return False
    target_id, key, n = st.session_state.pop(SHOWN)
    z = picked_point(st.session_state.get(key)) or st.session_state.pop(f"{key}-inject", None)  # tests inject
    if z is None or st.session_state.get(f"{key}-done"):
        return False
    st.session_state[f"{key}-done"] = True
    try:
        result = eng.click(z, action_key=click_key(eng, target_id, n), target_id=target_id)
    except EngineError as exc:
        if not results.refused_as_stale(exc):
            raise
        return False
    if _other_windows_click(result, z):
        st.session_state[results.STALE_NOTICE] = eng.STALE_MESSAGE
        return False
    if t is not None and t.target_id == target_id:
        results.remember(t, result)
    return not result.duplicate


def _other_windows_click(result, z) -> bool:
    """True if `result` is another window's click recorded under this click's key (same target,
    same click number), not this view's: this view's click was not recorded."""
    latent = result.attempt.latent
    return bool(result.duplicate and latent[0] is not None
                and (abs(latent[0] - z[0]) > 1e-9 or abs((latent[1] or 0.0) - z[1]) > 1e-9))


def corners(eng: SessionEngine, step: Step) -> None:
    """The behaviours at the four corners of the square, in both tasks."""
    data = eng.corners(step.method)
    for z in ((-1.0, 1.0), (1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)):
        st.markdown(f"*Corner {CORNER_NAMES[z]}*")
        cols = st.columns(len(data[z]))
        for col, (task, (states, _style)) in zip(cols, data[z].items()):
            with col:
                media.show(lambda s=states, t=task: media.driving_gif(eng.resources, s, t), eng.domain.task_name(task), eng)


def render(eng: SessionEngine, step: Step, shown_at: dt.datetime) -> None:
    t = step.target
    n = len(t.history)
    key = f"sq-{t.target_id}-{n}"
    # the click arrives as the chart's widget state: handle it before drawing, so the page shows
    # the new dot and the result in this same run (one script run per click)
    z = picked_point(st.session_state.get(key)) or st.session_state.pop(f"{key}-inject", None)  # tests inject
    if z is not None and not st.session_state.get(f"{key}-done"):
        st.session_state[f"{key}-done"] = True
        try:
            result = eng.click(z, action_key=click_key(eng, t.target_id, n), shown_at=shown_at, target_id=t.target_id)
        except EngineError as exc:
            if results.refused_as_stale(exc):
                st.rerun()  # the current step, with the notice
            if exc.retry:  # nothing was saved (e.g. disk full): the same click may be sent again
                st.session_state.pop(f"{key}-done", None)
            raise
        results.remember(t, result)
        if _other_windows_click(result, z):
            st.session_state[results.STALE_NOTICE] = eng.STALE_MESSAGE
            st.rerun()  # the current state (the other window's click) with the notice
        if result.target_status != "open":
            st.rerun()  # the ended page
        t = eng.step().target
        n = len(t.history)
        key = f"sq-{t.target_id}-{n}"
    left, right = st.columns([1, 1.2])
    with left:
        st.markdown("Click anywhere in the square.")
        st.session_state[SHOWN] = (t.target_id, key, n)
        show_square(key, [(a.latent[0], a.latent[1]) for a in t.history], [(a.latent[0], a.latent[1]) for a in t.earlier])
        if t.earlier:
            st.caption("Grey dots: your clicks for the earlier targets.")
    with right:
        last = results.current(t.target_id)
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
