"""The 1D slider (robot): task menu, slider over [-1, 1], Preview and Execute.

The same page serves every slider method: only the model behind it differs, and the page never
names it.
"""

from __future__ import annotations

import datetime as dt
import math

import numpy as np
import streamlit as st

from study.app import browser_clock, media, results
from study.engine import SessionEngine, Step, TargetView
from study.engine.errors import from_exception


NO_PREVIEW = ("No preview in {task}: here you set the slider from what you learned in the earlier "
              "tasks, and every Execute counts as an attempt.")


def end_labels(eng: SessionEngine, method: str, task: str) -> tuple[str, str]:
    """The slider's two ends in the participant's terms, e.g. ("closest to you (12.3 cm)",
    "farthest from you (38.0 cm)"): the behaviour decoded at -1 and +1 in `task`, measured once
    per browser session. Without a measurement the ends say only which is which, or nothing."""
    key = f"slider-ends:{method}:{task}"
    if key not in st.session_state:
        res = eng.resources
        try:
            model = res.models[method]
            ends = [float(res.measure(model.decode_task(np.array([v]), task), task)) for v in (-1.0, 1.0)]
        except Exception:  # a model or measure that fails here fails visibly on Preview/Execute
            ends = None
        st.session_state[key] = ends
    ends = st.session_state[key]
    if not ends or not all(np.isfinite(ends)) or ends[0] == ends[1]:
        return ("", "")
    dim = eng.domain.dims[0]
    words = ("closest to you", "farthest from you") if ends[0] < ends[1] else ("farthest from you", "closest to you")
    return tuple(f"{w} ({dim.format(v)})" for w, v in zip(words, ends))  # type: ignore[return-value]


BUTTONS = ("Preview", "Execute")


def restored_position(target: TargetView) -> float:
    """Where the slider starts in a new browser session: the position of the target's last
    recorded Preview or Execute (the one whose clip the page shows), else 0."""
    for a in reversed(target.history):
        if a.latent and a.latent[0] is not None and math.isfinite(float(a.latent[0])):
            return round(max(-1.0, min(1.0, float(a.latent[0]))), 2)
    return 0.0


def clock_key(target_id: int) -> str:
    """Session-state key of a target's browser timer (its value names the attempt page it timed)."""
    return f"clock-{target_id}"


def _act(eng: SessionEngine, target: TargetView, task: str, preview: bool, action_key: str, shown_at: dt.datetime,
         slider_key: str, page: str) -> None:
    value = float(st.session_state.get(slider_key, 0.0))
    times = browser_clock.times(st.session_state.get(clock_key(target.target_id)), page)
    try:
        # the measure and the backend run in a worker process (study.app.workers.offload)
        result = eng.slider(value, task, preview, action_key=action_key, shown_at=shown_at, target_id=target.target_id,
                            browser_times=times)
    except Exception as exc:  # EngineError: logged by the engine; shown on the page
        if not results.refused_as_stale(exc):
            st.session_state["slider_error"] = str(from_exception(exc))  # the participant's message
        return
    results.remember(target, result)


def render(eng: SessionEngine, step: Step, shown_at: dt.datetime) -> None:
    t = step.target
    tasks = list(eng.protocol.tasks)
    st.selectbox("Task", tasks, index=tasks.index(t.task), format_func=eng.domain.task_name,
                 disabled=True, key=f"task-{t.target_id}", help="Tasks come in a fixed order.")
    slider_key = f"slider-{t.target_id}"
    # a reload starts a new browser session: the slider comes back where the last Preview/Execute
    # of this target was made (the clip shown below is that position's), not at 0
    st.slider("Robot behaviour", -1.0, 1.0, restored_position(t), 0.01, key=slider_key, label_visibility="collapsed")
    left, right = end_labels(eng, step.method, t.task)
    if left:
        e1, e2 = st.columns(2)
        e1.caption(f"← {left}")
        e2.markdown(f"<div style='text-align:right;font-size:0.875rem;opacity:0.7'>{right} →</div>",
                    unsafe_allow_html=True)
    n = len(t.history)
    c1, c2 = st.columns(2)
    base = f"s{eng.session_id}:t{t.target_id}:n{n}"
    page = browser_clock.page_id(t.target_id, n)
    c1.button("Preview", disabled=not t.preview_allowed, key=f"pv-{t.target_id}-{n}",
              on_click=_act, args=(eng, t, t.task, True, f"{base}:preview", shown_at, slider_key, page),
              help=None if t.preview_allowed else NO_PREVIEW.format(task=eng.domain.task_name(t.task)))
    if not t.preview_allowed:
        c1.caption(NO_PREVIEW.format(task=eng.domain.task_name(t.task)))
    c2.button("Execute", type="primary", key=f"ex-{t.target_id}-{n}",
              on_click=_act, args=(eng, t, t.task, False, f"{base}:execute", shown_at, slider_key, page))
    err = st.session_state.pop("slider_error", None)
    if err:
        st.error(err)
    last = results.current(t.target_id) or results.restored(eng, t, step.method)
    if last is not None and (last.details or {}).get("refused"):
        st.warning(f"The robot could not perform this motion ({last.details['refused']}). "
                   + ("It counts as an attempt." if last.is_real else "Try another position."))
    elif last is not None:
        for task, path in last.trajectories.items():
            media.show(lambda p=path, k=task: media.robot_gif(eng.resources, p, k),
                       "Preview (simulation)" if not last.is_real else results.executed_caption(eng), eng)
        if last.is_real:
            st.markdown(results.outcome_text(eng.domain, last.outcomes[0], t.style, t.tolerance))
            results.show_contacts(last.details)
    executed = [a for a in t.history if a.is_real]
    if executed:
        dim = eng.domain.dims[0]
        st.caption("Previous executions: " + ", ".join(dim.format(a.outcomes[0].style[0]) for a in executed if a.outcomes))
    browser_clock.timer(clock_key(t.target_id), page, BUTTONS)  # last: it times the clips above
