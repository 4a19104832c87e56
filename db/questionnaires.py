"""Questionnaire answers: the Likert items (1-7) and open answers of each method's questionnaire,
and the final page that completes the session.

Every value is checked before anything is written (one bad value stores nothing); each write is
one short transaction (`db.session.run_write`). Free text may not hold NUL bytes (PostgreSQL
cannot store them; refused here so that SQLite and PostgreSQL behave the same).
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Mapping
from typing import Any, Optional

from sqlalchemy import Engine, select
from sqlalchemy.orm import Session as OrmSession

from db import validation as v
from db.lookups import session_row
from db.models import OpenAnswer, QuestionnaireAnswer
from db.session import run_write, session_scope
from db.values import ENDED_WITHOUT_DATA


def _answer_text(text: Any) -> str:
    """A free-text answer as stored: a string without NUL bytes (PostgreSQL cannot store them in
    text; refused here so that SQLite and PostgreSQL behave the same). ValueError otherwise."""
    if not isinstance(text, str):
        raise ValueError(f"answer text must be a string, got {type(text).__name__}")
    if "\x00" in text:
        raise ValueError("answer text must not contain NUL bytes (\\x00)")
    return text


def _checked_likert(method: str, answers: Mapping[str, int], scales: Mapping[str, Optional[str]]) -> dict[str, int]:
    """item id -> value of a Likert submission, every id, value (1-7) and scale id checked first
    (ValueError naming the bad one), so one bad value stores nothing."""
    v.identifier(method, "method")
    if not isinstance(answers, Mapping) or not answers:
        raise ValueError("answers must be a non-empty mapping item_id -> value 1-7")
    clean = {v.identifier(item, "item id"): v.likert(item, value) for item, value in answers.items()}
    for item, scale in scales.items():
        if scale is not None:
            v.identifier(scale, f"scale of {item!r}")
    return clean


def save_questionnaire(
    engine: Engine,
    session_id: int,
    method: str,
    answers: Mapping[str, int],
    scales: Mapping[str, Optional[str]],
    *,
    now: dt.datetime,
) -> int:
    """Store Likert answers (1–7, as given) for one method; re-submitting overwrites. Returns the count.

    Every value is checked before anything is written: one bad value stores nothing.
    """
    clean = _checked_likert(method, answers, scales)
    now = v.moment(now)

    def write(s: OrmSession) -> int:
        session_row(s, session_id)
        existing = {
            row.item_id: row
            for row in s.scalars(
                select(QuestionnaireAnswer).where(
                    QuestionnaireAnswer.session_id == session_id,
                    QuestionnaireAnswer.method == method,
                    QuestionnaireAnswer.item_id.in_(list(clean)),
                )
            )
        }
        for item, value in clean.items():
            row = existing.get(item)
            if row is None:
                row = QuestionnaireAnswer(session_id=session_id, method=method, item_id=item)
                s.add(row)
            row.value, row.scale, row.answered_at = value, scales.get(item), now
        return len(clean)

    return run_write(engine, write)


def submit_questionnaire(
    engine: Engine,
    session_id: int,
    method: str,
    answers: Mapping[str, int],
    scales: Mapping[str, Optional[str]],
    open_answers: Optional[Mapping[str, str]] = None,
    *,
    now: dt.datetime,
) -> tuple[bool, dict[str, int], dict[str, str]]:
    """One complete questionnaire submission for `method`: every Likert answer and every open
    answer in one transaction; **the first complete submission wins**.

    Returns (written, stored Likert answers, stored open answers of `method`): `written` is False
    when a submission for (session, method) was recorded before, and then nothing is written (the
    caller compares the stored answers with its own). Everything is checked before any write.
    """
    clean = _checked_likert(method, answers, scales)
    opens: dict[str, str] = {}
    for qid, text in (open_answers or {}).items():
        v.identifier(qid, "question id")
        _answer_text(text)
        opens[qid] = text
    now = v.moment(now)

    def write(s: OrmSession) -> tuple[bool, dict[str, int], dict[str, str]]:
        # the session row lock serialises two views' submissions (PostgreSQL; SQLite locks the file)
        session = session_row(s, session_id, lock=True)
        stored = dict(s.execute(
            select(QuestionnaireAnswer.item_id, QuestionnaireAnswer.value)
            .where(QuestionnaireAnswer.session_id == session_id, QuestionnaireAnswer.method == method)
        ).all())
        if stored:
            stored_open = dict(s.execute(
                select(OpenAnswer.question_id, OpenAnswer.text)
                .where(OpenAnswer.session_id == session_id, OpenAnswer.method == method)
            ).all())
            return False, stored, stored_open
        s.add_all(QuestionnaireAnswer(session_id=session_id, method=method, item_id=item, value=value,
                                      scale=scales.get(item), answered_at=now) for item, value in clean.items())
        s.add_all(OpenAnswer(session_id=session_id, method=method, question_id=qid, text=text, answered_at=now)
                  for qid, text in opens.items())
        return True, clean, opens

    return run_write(engine, write)


def complete_session(engine: Engine, session_id: int, final_answers: Mapping[str, str], *, now: dt.datetime) -> bool:
    """The final page: its open answers (method "final") and status "completed" (with `ended_at`)
    in one transaction, so a crash leaves both or neither. The first submission wins: a session
    already completed writes nothing and returns False."""
    opens: dict[str, str] = {}
    for qid, text in final_answers.items():
        v.identifier(qid, "question id")
        _answer_text(text)
        opens[qid] = text
    now = v.moment(now)

    def write(s: OrmSession) -> bool:
        session = session_row(s, session_id, lock=True)
        if session.status in ("completed",) + ENDED_WITHOUT_DATA:
            return False
        have = set(s.scalars(select(OpenAnswer.question_id).where(
            OpenAnswer.session_id == session_id, OpenAnswer.method == "final")).all())
        s.add_all(OpenAnswer(session_id=session_id, method="final", question_id=qid, text=text, answered_at=now)
                  for qid, text in opens.items() if qid not in have)
        session.status = "completed"
        session.ended_at = session.ended_at or now
        return True

    return run_write(engine, write)


def questionnaire_answers(engine: Engine, session_id: int, method: str) -> tuple[dict[str, int], dict[str, str]]:
    """The stored (Likert answers, open answers) of one method's questionnaire."""
    with session_scope(engine, read_only=True) as s:
        likert = dict(s.execute(
            select(QuestionnaireAnswer.item_id, QuestionnaireAnswer.value)
            .where(QuestionnaireAnswer.session_id == session_id, QuestionnaireAnswer.method == method)
        ).all())
        opens = dict(s.execute(
            select(OpenAnswer.question_id, OpenAnswer.text)
            .where(OpenAnswer.session_id == session_id, OpenAnswer.method == method)
        ).all())
    return likert, opens


def save_open_answer(
    engine: Engine, session_id: int, method: str, question_id: str, text: str, *, now: dt.datetime
) -> None:
    """Store an open-ended answer (free text, or a choice such as the preferred method)."""
    v.identifier(method, "method")
    v.identifier(question_id, "question id")
    _answer_text(text)
    now = v.moment(now)

    def write(s: OrmSession) -> None:
        session_row(s, session_id)
        row = s.scalar(
            select(OpenAnswer).where(
                OpenAnswer.session_id == session_id,
                OpenAnswer.method == method,
                OpenAnswer.question_id == question_id,
            )
        )
        if row is None:
            row = OpenAnswer(session_id=session_id, method=method, question_id=question_id)
            s.add(row)
        row.text, row.answered_at = text, now

    run_write(engine, write)
