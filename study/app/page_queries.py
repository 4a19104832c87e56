"""Active preference learning (APReL): two behaviours side by side, "I prefer A / B"."""

from __future__ import annotations

import datetime as dt
from typing import Sequence

import streamlit as st

from study.app import browser_clock, media, results
from study.domain import StudyDomain
from study.engine import SessionEngine, Step, TargetView
from study.engine.errors import from_exception


# how a preferred behaviour differs, per style dimension key: (more, less, the same when shown rounded)
COMPARATIVES = {
    "speed": ("faster", "slower", "equally fast"),
    "gap": ("with the larger gap", "with the smaller gap", "with the same gap"),
}


def answer_text(domain: StudyDomain, style_a: Sequence[float], style_b: Sequence[float], choice: int) -> str:
    """An answer in the participant's terms, e.g. "you preferred the faster car with the larger
    gap (A: 72 km/h, 18 ft) over B (60 km/h, 12 ft)": each dimension compared as shown (rounded);
    ValueError for a choice other than 0 (A) or 1 (B)."""
    if choice not in (0, 1):
        raise ValueError(f"an answer is A (0) or B (1), got {choice!r}")
    chosen, other = (style_a, style_b) if choice == 0 else (style_b, style_a)
    words, same_flags = [], []
    for d, c, o in zip(domain.dims, chosen, other):
        more, less, same = COMPARATIVES.get(d.key, (f"with the higher {d.short}", f"with the lower {d.short}", f"with the same {d.short}"))
        rc, ro = round(float(c), d.decimals), round(float(o), d.decimals)
        words.append(more if rc > ro else less if rc < ro else same)
        same_flags.append(rc == ro)
    name, other_name = ("A", "B") if choice == 0 else ("B", "A")
    both = f"({name}: {domain.format_style(chosen)}) over {other_name} ({domain.format_style(other)})"
    if all(same_flags):
        return f"you preferred {name} ({domain.format_style(chosen)}) over {other_name} ({domain.format_style(other)}), which look alike"
    lead = " and ".join(w for w in words if not w.startswith("with "))
    rest = "".join(f" {w}" for w in words if w.startswith("with "))
    return f"you preferred the {lead + ' ' if lead else ''}car{rest} {both}"


BUTTONS = ("I prefer A", "I prefer B")


def clock_key(target_id: int) -> str:
    """Session-state key of a target's browser timer (its value names the query page it timed)."""
    return f"clock-{target_id}"


def _answer(eng: SessionEngine, target: TargetView, choice: int, action_key: str, shown_at: dt.datetime, page: str,
            pair: tuple[int, int]) -> None:
    """A button's callback: the answer, recorded against the pair this page showed."""
    times = browser_clock.times(st.session_state.get(clock_key(target.target_id)), page)
    try:
        result = eng.answer_query(choice, action_key=action_key, shown_at=shown_at, target_id=target.target_id,
                                  browser_times=times, pair=pair)
    except Exception as exc:  # EngineError: logged by the engine
        if not results.refused_as_stale(exc):
            st.session_state["query_error"] = str(from_exception(exc))  # the participant's message
        return
    results.remember(target, result)


def render(eng: SessionEngine, step: Step, shown_at: dt.datetime) -> None:
    t = step.target
    q = eng.next_query()
    n = len(t.history)
    st.markdown(f"Which behaviour do you prefer? ({eng.domain.task_name(q.task)})")
    ca, cb = st.columns(2)
    base = f"s{eng.session_id}:t{t.target_id}:n{n}:query"
    page = browser_clock.page_id(t.target_id, n)
    for col, name, states, choice in ((ca, "A", q.states_a, 0), (cb, "B", q.states_b, 1)):
        with col:
            media.show(lambda s=states: media.driving_gif(eng.resources, s, q.task), f"Behaviour {name}", eng)
            st.button(f"I prefer {name}", key=f"pref-{t.target_id}-{n}-{name}", type="primary",
                      on_click=_answer, args=(eng, t, choice, base, shown_at, page, (q.a, q.b)))
    err = st.session_state.pop("query_error", None)
    if err:
        st.error(err)
    last = results.current(t.target_id) or results.restored(eng, t, step.method)
    if last is not None:
        results.show_driving(eng, last.trajectories, last.outcomes, "What the system learned from your answers",
                             t.style, t.tolerance)
    elif t.history:
        st.markdown("**What the system learned from your answers**")
        for o in t.history[-1].outcomes:
            st.markdown(results.outcome_text(eng.domain, o, t.style, t.tolerance))
    if t.history:
        st.markdown("**Your previous answers**")
        styles = eng.resources.pools[eng.protocol.aprel.query_task].styles  # pool index -> (km/h, ft)
        for a in t.history:
            if a.kind != "query" or a.choice not in (0, 1) or None in a.query:
                continue
            st.markdown(f"{a.number}. " + answer_text(eng.domain, styles[a.query[0]], styles[a.query[1]], int(a.choice)))
    browser_clock.timer(clock_key(t.target_id), page, BUTTONS)  # last: it times the clips above
