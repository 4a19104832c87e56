"""The participant side: one page per engine step, resumed from the database via `?token=`."""

from __future__ import annotations

from typing import Optional

import streamlit as st

from db import event_log, study_links, study_sessions
from db.errors import PlanFrozen
from study.app import auth, context, timing, page_queries, page_questionnaire, page_slider, page_square, pages_fixed, results
from study.domain import StudyDomain
from study.engine import EngineError, SessionEngine, Step
from study.engine.errors import from_exception


def get_engine(token: str) -> Optional[SessionEngine]:
    """The session engine of `token`, kept in this browser session (None + message if refused)."""
    try:
        cached = st.session_state.get("engine")
        if cached is not None and st.session_state.get("engine_token") == token:
            # a re-issued link invalidates this one at once, open tabs included (one indexed lookup)
            if study_sessions.session_id_for_token(cached.engine, token) == cached.session_id:
                return cached
            st.session_state.pop("engine", None)
        if not auth.participant_link_ok(token):  # bad links: rate-limited, logged in aggregate
            return None
        eng = SessionEngine.open(context.db_engine(), token, resources=context.resources_for, clock=context.now)
    except Exception as exc:  # EngineError; or the database cannot be reached for the link check
        show_error(from_exception(exc))
        return None
    st.session_state["engine"], st.session_state["engine_token"] = eng, token
    return eng


def join(study_id: object, join_key: object) -> None:
    """`?study=<id>&join=<key>`: register a new participant through the study's anonymous link
    (`db.study_links.join_study`, counterbalanced), move the address to their `?token=` (so a
    reload resumes, never registers again) and show their first page; or the closed/invalid page."""
    joined = st.session_state.get("joined_token")
    if joined is None:
        eng = context.db_engine()

        def register() -> str:
            # a declared analysis plan is registered (this enrollment freezes it); a protocol
            # changed after the freeze refuses every enrollment until amended
            from study.plan import ensure_plan
            from study.protocols import load_protocol, load_protocol_data

            ensure_plan(eng, load_protocol(str(study_id)), load_protocol_data(str(study_id)),
                        now=context.now())
            return study_links.join_study(eng, study_id, join_key, now=context.now()).token

        try:
            outcome = auth.study_link_visit(
                study_id, join_key, auth.client_id(), join=register,
                check=lambda: study_links.check_study_link(eng, study_id, join_key))
        except PlanFrozen as exc:
            event_log.log_event(eng, "error", str(exc), payload={"reason": "join"}, now=context.now())
            st.error("This study cannot take new participants right now. Please contact the "
                     "investigator.")
            return
        if outcome.token is None:
            if outcome.closed:
                st.title("This study is closed")
                st.markdown(outcome.message)
            else:
                st.error(outcome.message)
            return
        joined = st.session_state["joined_token"] = outcome.token
    st.query_params.clear()
    st.query_params["token"] = joined
    render(joined)


def shown_at(step: Step) -> object:
    """When the current page (step + attempts so far) was first displayed: the decision-time origin.

    Stamped by the run that draws the page: at its start, or (a square click, which is handled
    and followed by the next page in the same run) at the end of the run that drew the page after
    the click, never by the later run that brings the next action."""
    n = len(step.target.history) if step.target else 0
    key = f"shown:{step.id}:{n}"
    if key not in st.session_state:
        st.session_state[key] = context.now()
    return st.session_state[key]


# steps after which nothing is written for the session (not even page_shown events)
NO_DATA_STEPS = ("withdrawn", "declined")

HIDE_CHART_TOOLBAR = "<style>[data-testid='stElementToolbar']{display:none}</style>"


def render(token: str) -> None:
    """Show the participant's current step (chart toolbars hidden: no data tables of the square)."""
    if timing.enabled():
        timing.begin(str(token)[:12])
        try:
            _render(token)
        finally:
            timing.mark("run_end")
        return
    _render(token)


def _render(token: str) -> None:
    st.markdown(HIDE_CHART_TOOLBAR, unsafe_allow_html=True)
    eng = get_engine(token)
    if eng is None:
        return
    try:
        page(eng)
    except EngineError as exc:  # logged by the engine; progress untouched
        if exc.kind == "session_gone":
            _gone()
        else:
            show_error(exc)
    except Exception as exc:  # a failure outside the engine (e.g. drawing): a message, never a traceback
        error = from_exception(exc)
        if error.kind == "session_gone":  # deleted while this page was open
            _gone()
            return
        try:
            eng.log("error", error.detail, reason=error.kind, where="page")
        except EngineError:
            pass  # the engine wrote it to the Python log instead
        show_error(error)


def _gone() -> None:
    """The participant was deleted while this page was open: forget the session, the bad-link page."""
    for key in ("engine", "engine_token", "ended", "last_result"):
        st.session_state.pop(key, None)
    st.error(auth.INVALID_LINK)


def show_error(exc: EngineError) -> None:
    """An error as the participant sees it: the message, and a "Try again" when repeating can help."""
    st.error(str(exc))
    if exc.retry:
        st.button("Try again", key="retry_after_error")  # a click reruns the page


def page(eng: SessionEngine) -> None:
    """The current step's page (EngineError for anything that goes wrong)."""
    step = eng.step()
    if step.kind in NO_DATA_STEPS:  # withdrawn or declined: one page, nothing more recorded
        pages_fixed.declined(eng, step) if step.kind == "declined" else pages_fixed.withdrawn(eng, step)
        return
    if st.session_state.get("last_logged_step") != step.id:
        eng.log("page_shown", step.id)
        st.session_state["last_logged_step"] = step.id
    if page_square.stale_click(eng, step):  # a click on a square drawn before another window acted
        step = eng.step()
    notice = st.session_state.pop(results.STALE_NOTICE, None)
    if notice:  # an action of this view was refused: another window moved the session on
        st.warning(notice)
    if results.ended_page(eng):
        return
    when = shown_at(step)
    pages = {
        "consent": pages_fixed.consent, "instructions": pages_fixed.instructions,
        "questionnaire": page_questionnaire.questionnaire, "final": page_questionnaire.final,
        "done": pages_fixed.done, "withdrawn": pages_fixed.withdrawn,
    }
    if step.kind == "target":
        eng.resources  # load the models now: a failure shows here, not after an action
        top = st.container()
        after = {"square": page_square.render, "slider": page_slider.render, "queries": page_queries.render}[
            step.target.interface](eng, step, when)
        # the header after the page: an action handled in this run is counted (the square returns
        # the step it read after its click; the other pages are read again)
        now = after if isinstance(after, Step) else eng.step()
        with top:
            header(eng, now if now.kind == "target" else step)
        if now.kind == "target":
            shown_at(now)  # the page this run drew after an action: shown now, not at the next action
    else:
        pages[step.kind](eng, step)


def header(eng: SessionEngine, step: Step) -> None:
    """Title, target, attempts and (in practice) the remaining time."""
    t = step.target
    if t.block_kind == "practice":
        st.subheader(f"{step.label}: practice")
        practice_timer(eng, step.id, eng.protocol.practice.seconds)
        st.caption("Practise freely: targets here do not count. The experimenter can end the practice early.")
    else:
        st.subheader(f"{step.label}: target {t.index + 1} of {t.n_targets}")
    st.markdown(target_text(eng.domain, t.task, t.style, t.tolerance))
    if t.limit is not None:
        st.caption(f"Attempts used: {t.real_attempts} of {t.limit}" + (f" · previews: {t.previews}" if t.preview_allowed else ""))


def target_text(domain: StudyDomain, task: Optional[str], style: tuple[float, ...], tolerance: tuple[float, ...]) -> str:
    """The target sentence, from the study domain's dimension names and units."""
    where = "in both tasks" if task is None else f"in *{domain.task_name(task)}*"
    parts = [f"{d.name} **{d.format(v)}** (±{tol:.0f} {d.unit})" for d, v, tol in zip(domain.dims, style, tolerance)]
    return f"**Target** {where}: " + " and ".join(parts) + "."


def practice_timer(eng: SessionEngine, step_id: str, total_s: float) -> None:
    """A countdown refreshed every 5 s from the database; moves the page on when the time is up."""

    @st.fragment(run_every=5)
    def _tick() -> None:
        now = eng.step()
        if now.id != step_id or now.target is None or now.target.practice_remaining_s is None:
            st.rerun(scope="app")
        left = now.target.practice_remaining_s
        st.progress(max(0.0, min(1.0, left / total_s)), text=f"Practice time left: {int(left // 60)}:{int(left % 60):02d}")

    _tick()
