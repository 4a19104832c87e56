"""Consent, instructions, questionnaires, final questions and the closing pages."""

from __future__ import annotations

import streamlit as st

from study.app import results
from study.engine import EngineError, SessionEngine, Step

CONSENT = """You are invited to take part in a study about teaching robots how to behave. You will set
the behaviour of a robot (a car or a robot arm) with two different interfaces and answer short
questionnaires. It takes about 30–45 minutes. Only a pseudonymous code is stored with your answers;
no name or e-mail address. You may stop at any time without giving a reason."""

INSTRUCTIONS = {
    "square": "**Square:** click anywhere in the square. Each point is a behaviour; the robot performs it "
              "in every task at once. Dots show where you clicked before.",
    "slider": "**Slider:** choose a position on the slider; *Preview* shows the motion in simulation "
              "(where allowed), *Execute* runs it on the robot and shows the distance it kept from you.",
    "queries": "**Comparisons:** watch two behaviours and say which one you prefer. After each answer the "
               "system shows the behaviour it has learned.",
}


def consent(eng: SessionEngine, step: Step) -> None:
    st.title("Welcome")
    st.markdown(CONSENT)
    agreed = st.checkbox("I have read the information above and agree to take part.", key="consent_box")
    if st.button("Continue", disabled=not agreed, type="primary", key="consent_go"):
        eng.accept_consent()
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
        st.markdown(INSTRUCTIONS[kind])
    st.markdown("You cannot go back to change an answer. After each interface there is a short questionnaire.")
    if st.button("Start", type="primary", key="instructions_go"):
        eng.finish_instructions()
        st.rerun()


QUESTIONNAIRE_ERROR = "questionnaire_error"  # session-state key: what the Submit callback met


def _submit_questionnaire(eng: SessionEngine, step: Step) -> None:
    """The Submit button's callback: runs before the page, so a submission from a window whose
    questionnaire another window already submitted is refused with "this session continues in
    another window" above the current step (not silently dropped); other errors show on the page."""
    answers = {item_id: st.session_state.get(f"q-{step.method}-{item_id}") for item_id, _, _ in step.items}
    opens = {qid: st.session_state.get(f"o-{step.method}-{qid}") or "" for qid, _ in step.open_questions}
    missing = [i for i, v in answers.items() if v is None]
    if missing and step.method not in eng.state.questionnaires:
        st.session_state[QUESTIONNAIRE_ERROR] = f"Please answer every statement ({len(missing)} left)."
        eng.log("error", "questionnaire incomplete", reason="bad_answers", missing=missing)
        return
    try:
        eng.submit_questionnaire(step.method, answers, opens)
    except EngineError as exc:
        if not results.refused_as_stale(exc):  # stale: the current step + the notice
            st.session_state[QUESTIONNAIRE_ERROR] = exc


def questionnaire(eng: SessionEngine, step: Step) -> None:
    st.title(f"Questions about {step.label}")
    st.caption("1 = strongly disagree … 7 = strongly agree")
    with st.form(f"q-{step.method}"):
        for item_id, text, _scale in step.items:
            st.radio(text, [1, 2, 3, 4, 5, 6, 7], index=None, horizontal=True, key=f"q-{step.method}-{item_id}")
        for qid, text in step.open_questions:
            st.text_area(text, key=f"o-{step.method}-{qid}")
        st.form_submit_button("Submit", type="primary", on_click=_submit_questionnaire, args=(eng, step))
    error = st.session_state.pop(QUESTIONNAIRE_ERROR, None)
    if isinstance(error, EngineError):
        raise error  # shown by the participant page (with "Try again" when repeating can help)
    if error:
        st.error(error)


def final(eng: SessionEngine, step: Step) -> None:
    st.title("Last questions")
    with st.form("final"):
        label = st.radio("Overall, which interface did you prefer?", list(step.labels), index=None, key="final_pref")
        comments = st.text_area("Any other comments?", key="final_comments")
        sent = st.form_submit_button("Finish", type="primary")
    if sent:
        if label is None:
            st.error("Please choose the interface you preferred.")
            eng.log("error", "final preference missing", reason="bad_answers")
            return
        eng.submit_final(step.choices[step.labels.index(label)], comments)
        st.rerun()


def done(eng: SessionEngine, step: Step) -> None:
    st.title("Thank you!")
    st.markdown("Your session is complete. Thank you for taking part. You can close this page.")


def withdrawn(eng: SessionEngine, step: Step) -> None:
    st.title("Session ended")
    st.markdown("This session has ended. Please speak to the experimenter.")
