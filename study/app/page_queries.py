"""Active preference learning (APReL): two behaviours side by side, "I prefer A / B"."""

from __future__ import annotations

import datetime as dt

import streamlit as st

from study.app import media, results
from study.engine import SessionEngine, Step


def _answer(eng: SessionEngine, target_id: int, choice: int, action_key: str, shown_at: dt.datetime) -> None:
    try:
        result = eng.answer_query(choice, action_key=action_key, shown_at=shown_at, target_id=target_id)
    except Exception as exc:  # EngineError: logged by the engine
        if not results.refused_as_stale(exc):
            st.session_state["query_error"] = str(exc)
        return
    results.remember(target_id, result)


def render(eng: SessionEngine, step: Step, shown_at: dt.datetime) -> None:
    t = step.target
    q = eng.next_query()
    n = len(t.history)
    st.markdown(f"Which behaviour do you prefer? ({eng.domain.task_name(q.task)})")
    ca, cb = st.columns(2)
    base = f"s{eng.session_id}:t{t.target_id}:n{n}:query"
    for col, name, states, choice in ((ca, "A", q.states_a, 0), (cb, "B", q.states_b, 1)):
        with col:
            media.show(lambda s=states: media.driving_gif(eng.resources, s, q.task), f"Behaviour {name}", eng)
            st.button(f"I prefer {name}", key=f"pref-{t.target_id}-{n}-{name}", type="primary",
                      on_click=_answer, args=(eng, t.target_id, choice, base, shown_at))
    err = st.session_state.pop("query_error", None)
    if err:
        st.error(err)
    last = results.current(t.target_id)
    if last is not None:
        results.show_driving(eng, last.trajectories, last.outcomes, "What the system learned from your answers")
    elif t.history:
        st.markdown("**What the system learned from your answers**")
        for o in t.history[-1].outcomes:
            st.markdown(results.outcome_text(eng.domain, o))
    if t.history:
        st.markdown("**Your previous answers**")
        for a in t.history:
            st.markdown(f"{a.number}. preferred {'A' if a.choice == 0 else 'B'}")
