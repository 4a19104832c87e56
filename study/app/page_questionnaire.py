"""The questionnaire after each interface and the final questions, saved as they are answered.

Every answer is written to the database the moment it is given (an `answer_draft` event: the
page, the question, the value) and put back into the page after a reload, so a partly answered
questionnaire survives; the submission itself is still one transaction
(`SessionEngine.submit_questionnaire` / `submit_final`), and drafts are never analysed as answers.
"""

from __future__ import annotations

from typing import Any

import streamlit as st

from db import event_log
from study.app import pages_fixed, results
from study.engine import EngineError, SessionEngine, Step

DRAFT_EVENT = "answer_draft"
LIKERT = [1, 2, 3, 4, 5, 6, 7]


def _save(eng: SessionEngine, page: str, question: str, widget_key: str) -> None:
    """on_change: write the answer just given (a text is written when the box loses focus)."""
    value = st.session_state.get(widget_key)
    eng.log(DRAFT_EVENT, page=page, question=question, value=value)


def drafts(eng: SessionEngine, page: str) -> dict[str, Any]:
    """The latest answer given to each question of `page` (from the database)."""
    out: dict[str, Any] = {}
    for p in event_log.session_event_payloads(eng.engine, eng.session_id, DRAFT_EVENT):
        if p.get("page") == page and isinstance(p.get("question"), str):
            out[p["question"]] = p.get("value")
    return out


def _restore(eng: SessionEngine, page: str, keys: dict[str, str], valid: dict[str, Any]) -> None:
    """Put the saved answers of `page` into its widgets, once per browser session (`keys`:
    question -> widget key; `valid`: question -> the values the widget accepts, or str)."""
    flag = f"drafts-restored:{page}"
    if st.session_state.get(flag):
        return
    st.session_state[flag] = True
    for question, value in drafts(eng, page).items():
        key = keys.get(question)
        ok = valid.get(question)
        if key is None or value is None or key in st.session_state:
            continue
        if (ok is str and isinstance(value, str)) or (isinstance(ok, list) and value in ok):
            st.session_state[key] = value


def questionnaire(eng: SessionEngine, step: Step) -> None:
    st.title(f"Questions about {step.label}")
    st.caption("1 = strongly disagree … 7 = strongly agree. Your answers are saved as you give them.")
    page = f"q-{step.method}"
    likert_keys = {item_id: f"q-{step.method}-{item_id}" for item_id, _, _ in step.items}
    open_keys = {qid: f"o-{step.method}-{qid}" for qid, _ in step.open_questions}
    _restore(eng, page, {**likert_keys, **open_keys},
             {**{q: LIKERT for q in likert_keys}, **{q: str for q in open_keys}})
    missing = set(st.session_state.get(pages_fixed.missing_key(step.method), ()))
    for number, (item_id, text, _scale) in enumerate(step.items, start=1):
        k = likert_keys[item_id]
        st.radio(f"{number}. {text}", LIKERT, index=None, horizontal=True, key=k,
                 on_change=_save, args=(eng, page, item_id, k))
        if item_id in missing and st.session_state.get(k) is None:  # after a Submit that left it out
            st.markdown(f":red[**Statement {number} is not answered yet.**]")
    for qid, text in step.open_questions:
        k = open_keys[qid]
        st.text_area(text, key=k, on_change=_save, args=(eng, page, qid, k))
    # the callback runs before the next page run: a Submit from a window whose questionnaire another
    # window already submitted gets "this session continues in another window" (not dropped silently)
    st.button("Submit", type="primary", key=f"{page}-submit", on_click=pages_fixed.submit_questionnaire,
              args=(eng, step))
    error = st.session_state.pop(pages_fixed.QUESTIONNAIRE_ERROR, None)
    if isinstance(error, EngineError):
        raise error  # shown by the participant page (with "Try again" when repeating can help)
    if error:
        st.error(error)


def final(eng: SessionEngine, step: Step) -> None:
    st.title("Last questions")
    page = "final"
    labels = list(step.labels)
    _restore(eng, page, {"preferred": "final_pref", "comments": "final_comments"}, {"preferred": labels, "comments": str})
    st.radio("Overall, which interface did you prefer?", labels, index=None, key="final_pref",
             on_change=_save, args=(eng, page, "preferred", "final_pref"))
    st.text_area("Any other comments?", key="final_comments",
                 on_change=_save, args=(eng, page, "comments", "final_comments"))
    # a callback, run before the next page run: a Finish from a window whose session another window
    # already finished gets "this session continues in another window" above the thank-you page
    st.button("Finish", type="primary", key="final-submit", on_click=_finish, args=(eng, step))
    error = st.session_state.pop(FINAL_ERROR, None)
    if error:
        st.error(error)


FINAL_ERROR = "final_error"  # session-state key: what the Finish callback met


def _finish(eng: SessionEngine, step: Step) -> None:
    """The Finish button's callback: the preferred interface and the comments, submitted once."""
    label = st.session_state.get("final_pref")
    labels = list(step.labels)
    if label not in labels:
        st.session_state[FINAL_ERROR] = "Please choose the interface you preferred."
        eng.log("error", "final preference missing", reason="bad_answers")
        return
    try:
        eng.submit_final(step.choices[labels.index(label)], st.session_state.get("final_comments") or "")
    except EngineError as exc:
        if not results.refused_as_stale(exc):  # another view finished first: its page + the notice
            st.session_state[FINAL_ERROR] = str(exc)
