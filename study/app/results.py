"""Showing what an attempt achieved: animations per task, achieved style, tolerance flags."""

from __future__ import annotations

from typing import Any, Sequence

import streamlit as st

from study.app import media
from study.engine import AttemptResult, SessionEngine, TaskOutcome

NICE = {"highway": "Highway", "intersection": "Intersection", "handover_plate": "Handover plate",
        "place_cup": "Place cup", "pour_coffee": "Pour coffee"}


def outcome_text(o: TaskOutcome) -> str:
    mark = "✅ within tolerance" if o.within else "❌ not within tolerance"
    if len(o.style) == 2:
        return f"{NICE.get(o.task, o.task)}: speed **{o.style[0]:.0f} km/h**, distance **{o.style[1]:.0f} ft** — {mark}"
    return f"{NICE.get(o.task, o.task)}: distance kept **{o.style[0]:.1f} cm** — {mark}"


def show_driving(eng: SessionEngine, trajectories: dict[str, Any], outcomes: Sequence[TaskOutcome], title: str) -> None:
    """Both tasks side by side with their achieved style."""
    st.markdown(f"**{title}**")
    by_task = {o.task: o for o in outcomes}
    cols = st.columns(max(1, len(trajectories)))
    for col, (task, states) in zip(cols, trajectories.items()):
        with col:
            media.show(lambda s=states, t=task: media.driving_gif(eng.resources, s, t), NICE.get(task, task), eng)
            if task in by_task:
                st.markdown(outcome_text(by_task[task]))
            else:
                st.warning(f"{NICE.get(task, task)}: the style of this behaviour could not be measured.")


def flash(eng: SessionEngine, target_id: int) -> None:
    """After a target ended, say so once on the next page."""
    last = st.session_state.get("last_result")
    if not last or last[0] == target_id:
        return
    result: AttemptResult = last[1]
    if result.target_status == "succeeded":
        st.success("Target reached! Here is the next one.")
    elif result.target_status == "exhausted":
        st.info("No attempts left for that target. Here is the next one.")
    st.session_state.pop("last_result", None)


def current(target_id: int) -> AttemptResult | None:
    """The last result of this target in this browser session, if any."""
    last = st.session_state.get("last_result")
    return last[1] if last and last[0] == target_id else None


def remember(target_id: int, result: AttemptResult) -> None:
    st.session_state["last_result"] = (target_id, result)
