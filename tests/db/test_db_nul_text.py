"""Issue 19 D3: a NUL byte in free text. PostgreSQL cannot store it in text (psycopg raises
DataError), which left a participant stuck on the questionnaire; now `db.questionnaires` refuses it
with a clear ValueError on every backend, the engine strips it before the database, and a
DataError that still got through reads as "bad_input" (`db.session.failure_kind`)."""

from __future__ import annotations

import pytest
from sqlalchemy import text
from sqlalchemy.exc import DBAPIError

from db import enrollment, questionnaires
from db.models import utcnow
from db.session import failure_kind, session_scope


def test_nul_in_free_text_is_refused_before_the_database(engine) -> None:
    enrollment.ensure_study(engine, "driving", "t", ["pecan", "aprel"], now=utcnow())
    reg = enrollment.register_participant(engine, "N01", "driving", now=utcnow())
    with pytest.raises(ValueError, match="NUL"):
        questionnaires.save_open_answer(engine, reg.session_id, "final", "comments", "a\x00b", now=utcnow())
    with pytest.raises(ValueError, match="NUL"):
        questionnaires.submit_questionnaire(engine, reg.session_id, "pecan", {"easy": 3}, {"easy": None},
                                            {"comments": "x\x00"}, now=utcnow())
    questionnaires.save_open_answer(engine, reg.session_id, "final", "comments", "ab", now=utcnow())  # still works
    assert questionnaires.questionnaire_answers(engine, reg.session_id, "final")[1] == {"comments": "ab"}


def test_a_nul_that_reaches_postgresql_reads_as_bad_input(engine) -> None:
    if engine.dialect.name != "postgresql":
        pytest.skip("SQLite stores NUL bytes in text; only PostgreSQL refuses them")
    with pytest.raises(DBAPIError) as info:
        with session_scope(engine) as s:
            s.execute(text("SELECT CAST(:t AS text)"), {"t": "a\x00b"})
    assert failure_kind(info.value) == "bad_input"
