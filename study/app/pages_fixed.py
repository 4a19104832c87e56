"""Consent, instructions, questionnaires, final questions and the closing pages."""

from __future__ import annotations

import streamlit as st

from study.engine import SessionEngine, Step

INSTRUCTIONS = {
    "square": "**Square:** click anywhere in the square. Each point is a behaviour; the robot performs it "
              "in every task at once. Dots show where you clicked before.",
    "slider": "**Slider:** choose a position on the slider; *Preview* shows the motion in simulation "
              "(where allowed), *Execute* runs it on the robot and shows the distance it kept from you.",
    "queries": "**Comparisons:** watch two behaviours and say which one you prefer. After each answer the "
               "system shows the behaviour it has learned.",
}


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
        st.markdown(INSTRUCTIONS[kind])
    st.markdown("You cannot go back to change an answer. After each interface there is a short questionnaire.")
    if st.button("Start", type="primary", key="instructions_go"):
        eng.finish_instructions()
        st.rerun()


def questionnaire(eng: SessionEngine, step: Step) -> None:
    st.title(f"Questions about {step.label}")
    st.caption("1 = strongly disagree … 7 = strongly agree")
    with st.form(f"q-{step.method}"):
        answers = {}
        for item_id, text, _scale in step.items:
            answers[item_id] = st.radio(text, [1, 2, 3, 4, 5, 6, 7], index=None, horizontal=True, key=f"q-{step.method}-{item_id}")
        opens = {qid: st.text_area(text, key=f"o-{step.method}-{qid}") for qid, text in step.open_questions}
        sent = st.form_submit_button("Submit", type="primary")
    if sent:
        missing = [i for i, v in answers.items() if v is None]
        if missing:
            st.error(f"Please answer every statement ({len(missing)} left).")
            eng.log("error", "questionnaire incomplete", reason="bad_answers", missing=missing)
            return
        eng.submit_questionnaire(step.method, answers, opens)
        st.rerun()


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


def withdrawn(eng: SessionEngine, step: Step) -> None:
    st.title("Session ended")
    st.markdown("This session has ended. Please speak to the experimenter.")
