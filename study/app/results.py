"""Showing what an attempt achieved: animations per task, achieved style, tolerance flags."""

from __future__ import annotations

from typing import Any, Sequence

import streamlit as st

from study.app import media
from study.domain import StudyDomain
from study.engine import AttemptResult, EngineError, Outcome, SessionEngine

STALE_NOTICE = "stale_notice"  # session-state key: a refusal shown above whatever step comes next


def refused_as_stale(exc: Exception) -> bool:
    """Keep a stale-step refusal (another window moved the session on) for the next run's page,
    which shows the current step; True if `exc` was one."""
    if isinstance(exc, EngineError) and exc.kind == "stale_step":
        st.session_state[STALE_NOTICE] = str(exc)
        return True
    return False


def within_text(within: bool) -> str:
    """The tolerance check as coloured words (no emoji: not every browser has the font)."""
    return ":green[**within tolerance**]" if within else ":red[**not within tolerance**]"


def outcome_text(domain: StudyDomain, o: Outcome) -> str:
    """An outcome as "<task>: <dimension> **value unit**, … — within tolerance" (the domain's words)."""
    parts = ", ".join(f"{d.short} **{d.format(v)}**" for d, v in zip(domain.dims, o.style))
    return f"{domain.task_name(o.task)}: {parts} — {within_text(o.within)}"


def show_driving(eng: SessionEngine, trajectories: dict[str, Any], outcomes: Sequence[Outcome], title: str) -> None:
    """Both tasks side by side with their achieved style."""
    st.markdown(f"**{title}**")
    by_task = {o.task: o for o in outcomes}
    cols = st.columns(max(1, len(trajectories)))
    for col, (task, states) in zip(cols, trajectories.items()):
        with col:
            media.show(lambda s=states, t=task: media.driving_gif(eng.resources, s, t), eng.domain.task_name(task), eng)
            if task in by_task:
                st.markdown(outcome_text(eng.domain, by_task[task]))
            else:
                st.warning(f"{eng.domain.task_name(task)}: the style of this behaviour could not be measured.")


def ended_page(eng: SessionEngine) -> bool:
    """After a target ended, show its last result and wait for Continue (True if shown).

    Browser-session state only: the attempt is already in the database, so a refresh simply
    skips this page.
    """
    result: AttemptResult | None = st.session_state.get("ended")
    if result is None:
        return False
    st.title("Target reached!" if result.target_status == "succeeded" else "No attempts left for this target")
    if (result.details or {}).get("refused"):
        st.warning(f"The robot could not perform the last motion ({result.details['refused']}).")
    elif eng.domain.id == "driving":
        show_driving(eng, result.trajectories, result.outcomes,
                     f"Your click {result.number}" if result.kind == "click" else "What the system learned from your answers")
    else:
        for task, path in result.trajectories.items():
            media.show(lambda p=path, k=task: media.robot_gif(eng.resources, p, k), "Executed on the robot", eng)
        for o in result.outcomes:
            st.markdown(outcome_text(eng.domain, o))
    if st.button("Continue", type="primary", key=f"ended_go_{result.attempt_id}"):
        st.session_state.pop("ended", None)
        st.session_state.pop("last_result", None)
        st.rerun()
    return True


def current(target_id: int) -> AttemptResult | None:
    """The last result of this target in this browser session, if any."""
    last = st.session_state.get("last_result")
    return last[1] if last and last[0] == target_id else None


def remember(target_id: int, result: AttemptResult) -> None:
    """Keep the result to show; a result that ended its target gets the ended page first."""
    st.session_state["last_result"] = (target_id, result)
    if result.target_status != "open":
        st.session_state["ended"] = result
