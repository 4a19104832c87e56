"""The 1D slider (robot): task menu, slider over [-1, 1], Preview and Execute.

The same page serves every slider method: only the model behind it differs, and the page never
names it.
"""

from __future__ import annotations

import datetime as dt

import streamlit as st

from study.app import media, results
from study.engine import SessionEngine, Step


def _act(eng: SessionEngine, target_id: int, task: str, preview: bool, action_key: str, shown_at: dt.datetime, slider_key: str) -> None:
    value = float(st.session_state.get(slider_key, 0.0))
    try:
        with media.PYBULLET_LOCK:  # the simulated robot backend runs pybullet
            result = eng.slider(value, task, preview, action_key=action_key, shown_at=shown_at, target_id=target_id)
    except Exception as exc:  # EngineError: logged by the engine; shown on the page
        if not results.refused_as_stale(exc):
            st.session_state["slider_error"] = str(exc)
        return
    results.remember(target_id, result)


def render(eng: SessionEngine, step: Step, shown_at: dt.datetime) -> None:
    t = step.target
    tasks = list(eng.protocol.tasks)
    st.selectbox("Task", tasks, index=tasks.index(t.task), format_func=eng.domain.task_name,
                 disabled=True, key=f"task-{t.target_id}", help="Tasks come in a fixed order.")
    slider_key = f"slider-{t.target_id}"
    st.slider("Robot behaviour", -1.0, 1.0, 0.0, 0.01, key=slider_key, label_visibility="collapsed")
    n = len(t.history)
    c1, c2 = st.columns(2)
    base = f"s{eng.session_id}:t{t.target_id}:n{n}"
    c1.button("Preview", disabled=not t.preview_allowed, key=f"pv-{t.target_id}-{n}",
              on_click=_act, args=(eng, t.target_id, t.task, True, f"{base}:preview", shown_at, slider_key),
              help=None if t.preview_allowed else "No preview in this task.")
    c2.button("Execute", type="primary", key=f"ex-{t.target_id}-{n}",
              on_click=_act, args=(eng, t.target_id, t.task, False, f"{base}:execute", shown_at, slider_key))
    err = st.session_state.pop("slider_error", None)
    if err:
        st.error(err)
    last = results.current(t.target_id)
    if last is not None and (last.details or {}).get("refused"):
        st.warning(f"The robot could not perform this motion ({last.details['refused']}). "
                   + ("It counts as an attempt." if last.is_real else "Try another position."))
    elif last is not None:
        for task, path in last.trajectories.items():
            media.show(lambda p=path, k=task: media.robot_gif(eng.resources, p, k),
                       "Preview (simulation)" if not last.is_real else "Executed on the robot", eng)
        if last.is_real:
            o, dim = last.outcomes[0], eng.domain.dims[0]
            st.markdown(f"Closest the robot came to you: **{dim.format(o.style[0])}** (target {dim.format(t.style[0])}) — "
                        + results.within_text(o.within))
    executed = [a for a in t.history if a.is_real]
    if executed:
        dim = eng.domain.dims[0]
        st.caption("Previous executions: " + ", ".join(dim.format(a.outcomes[0].style[0]) for a in executed if a.outcomes))
