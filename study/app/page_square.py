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
        if result.target_status != "open":
            st.rerun()  # the ended page
        t = eng.step().target
        n = len(t.history)
        key = f"sq-{t.target_id}-{n}"
    left, right = st.columns([1, 1.2])
    with left:
        st.markdown("Click anywhere in the square.")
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
