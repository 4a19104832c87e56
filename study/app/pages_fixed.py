"""Consent, instructions, questionnaires, final questions and the closing pages."""

from __future__ import annotations

import streamlit as st

from db.study_links import JOIN_EVENT
from study.app import results
from study.domain import StudyDomain
from study.engine import EngineError, SessionEngine, Step

# per interface; "{agent}" is what the participant teaches in the study's domain (robot, car)
INSTRUCTIONS = {
    "square": "**Square:** click anywhere in the square. Each point is a behaviour; the {agent} performs it "
              "in every task at once. Dots show where you clicked before.",
    "slider": "**Slider:** choose a position on the slider; *Preview* shows the motion in simulation "
              "(where allowed), *Execute* runs it on the {agent} and shows the distance it kept from you.",
    "queries": "**Comparisons:** watch two behaviours and say which one you prefer. After each answer the "
               "system shows the behaviour it has learned.",
}


def instruction(domain: StudyDomain, interface: str) -> str:
    """The instruction of one interface in the domain's words ("the car performs it ...")."""
    return INSTRUCTIONS[interface].format_map(domain.words)


def consent(eng: SessionEngine, step: Step) -> None:
    """The protocol's information sheet and contacts; consent or "I do not consent" (recorded as a
    `consent_declined` event and status declined, then the decline page; nothing more recorded)."""
    texts = eng.protocol.texts
    st.title("Welcome")
    st.markdown(texts.consent)
    st.markdown(texts.contacts_markdown())
    agreed = st.checkbox("I have read the information above and agree to take part.", key="consent_box")
    c1, c2 = st.columns(2)
    if c1.button("Continue", disabled=not agreed, type="primary", key="consent_go"):
        eng.accept_consent()
        st.rerun()
    if c2.button("I do not consent", key="consent_decline"):
        eng.decline_consent()
        st.rerun()


def instructions(eng: SessionEngine, step: Step) -> None:
    st.title("Instructions")
    p = eng.protocol
    st.markdown(
        f"You will use {len(p.conditions)} interfaces, one after the other. For each one you get target "
        "behaviours to reach; a target ends when you reach it"
        + (f" or after {p.attempt_limit} attempts" if p.attempt_limit else "") + "."
    )
    if p.practice is not None:
        st.markdown(f"Before each interface you can practise for {p.practice.minutes:.0f} minutes.")
    for kind in dict.fromkeys(p.interfaces[m] for m in eng.state.condition_order):
        st.markdown(instruction(eng.domain, kind))
    st.markdown("You cannot go back to change an answer. After each interface there is a short questionnaire.")
    if st.button("Start", type="primary", key="instructions_go"):
        eng.finish_instructions()
        st.rerun()


QUESTIONNAIRE_ERROR = "questionnaire_error"  # session-state key: what the Submit callback met


def missing_key(method: str) -> str:
    """Session-state key: the items a Submit of `method`'s questionnaire found unanswered."""
    return f"q-missing:{method}"


def submit_questionnaire(eng: SessionEngine, step: Step) -> None:
    """The Submit button's callback: runs before the page, so a submission from a window whose
    questionnaire another window already submitted is refused with "this session continues in
    another window" above the current step (not silently dropped); other errors show on the page."""
    answers = {item_id: st.session_state.get(f"q-{step.method}-{item_id}") for item_id, _, _ in step.items}
    opens = {qid: st.session_state.get(f"o-{step.method}-{qid}") or "" for qid, _ in step.open_questions}
    missing = [i for i, v in answers.items() if v is None]
    if missing and step.method not in eng.state.questionnaires:
        numbers = [n for n, (item_id, _, _) in enumerate(step.items, start=1) if item_id in missing]
        listed = ", ".join(map(str, numbers))
        st.session_state[QUESTIONNAIRE_ERROR] = (
            f"Please answer every statement: {len(missing)} of {len(step.items)} are not answered yet "
            f"(statement{'s' if len(numbers) > 1 else ''} {listed}, marked in red above).")
        st.session_state[missing_key(step.method)] = missing
        eng.log("error", "questionnaire incomplete", reason="bad_answers", missing=missing)
        return
    st.session_state.pop(missing_key(step.method), None)
    try:
        eng.submit_questionnaire(step.method, answers, opens)
    except EngineError as exc:
        if not results.refused_as_stale(exc):  # stale: the current step + the notice
            st.session_state[QUESTIONNAIRE_ERROR] = exc


def done(eng: SessionEngine, step: Step) -> None:
    """The debrief, the contacts, the participant's code and (online panels) the completion code
    and the button back to the panel. A button, not an automatic redirect: the debrief is read first."""
    texts = eng.protocol.texts
    st.title("Thank you!")
    st.markdown("Your session is complete.")
    st.markdown(texts.debrief)
    st.markdown(texts.contacts_markdown())
    st.caption(f"Your participant code: {eng.participant_code} (quote it if you contact us).")
    completion = texts.completion
    if completion is not None and completion.code:
        st.markdown("Your completion code (enter it on the panel's page):")
        st.code(completion.code, language=None)
    if completion is not None and completion.redirect_url:
        st.link_button("Return to the panel", completion.redirect_url, type="primary")
    else:
        st.markdown("You can close this page.")


def declined(eng: SessionEngine, step: Step) -> None:
    """After "I do not consent": the protocol's decline text and the contacts; no buttons."""
    texts = eng.protocol.texts
    st.title("Thank you")
    st.markdown(texts.decline)
    st.markdown(texts.contacts_markdown())


WITHDRAWN_LAB = "This session has ended. Please speak to the experimenter."
WITHDRAWN_ONLINE = ("This session has ended; nothing more will be recorded, and you can close this page. "
                    "If you have questions, please write to the investigator below and quote your participant code.")


def online(eng: SessionEngine) -> bool:
    """Whether the participant takes part remotely: joined through the study's anonymous link, or
    the protocol is set up for an online panel (a completion code or return address)."""
    return JOIN_EVENT in eng.state.events or (eng.protocol.texts is not None and eng.protocol.texts.completion is not None)


def withdrawn(eng: SessionEngine, step: Step) -> None:
    """The page of a withdrawn session: in the lab "speak to the experimenter"; online (nobody to
    speak to) the contacts and the participant's code."""
    st.title("Session ended")
    if not online(eng):
        st.markdown(WITHDRAWN_LAB)
        return
    st.markdown(WITHDRAWN_ONLINE)
    st.markdown(eng.protocol.texts.contacts_markdown())
    st.caption(f"Your participant code: {eng.participant_code}")
