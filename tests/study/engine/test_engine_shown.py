"""Every answer is recorded against what the page showed (issue 33 item 5): the query pair, the
target, the position; another view's different action under the same key is refused as stale,
and a second view's different final answers are refused, never silently dropped."""

from __future__ import annotations

from pathlib import Path

import pytest
from sqlalchemy import func, select

from db import models as m
from db import enrollment, questionnaires
from db.models import utcnow
from db.session import init_db, session_scope
from study.engine import EngineError, SessionEngine
from study.protocols import load_protocol
from study_fakes import fake_driving_resources, fake_robot_resources


@pytest.fixture()
def db(tmp_path: Path):
    engine = init_db(f"sqlite:///{tmp_path / 'shown.sqlite'}")
    for sid in ("robot", "driving"):
        p = load_protocol(sid)
        enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    yield engine
    engine.dispose()


def _count(engine, *where) -> int:
    with session_scope(engine, read_only=True) as s:
        return s.scalar(select(func.count()).select_from(m.Attempt).where(*where))


def _two_views(db, code: str, study: str):
    reg = enrollment.register_participant(db, code, study, now=utcnow())
    res = fake_robot_resources() if study == "robot" else fake_driving_resources(grid=(6, 5))
    one = SessionEngine.open(db, reg.token, resources=res)
    one.accept_consent(); one.finish_instructions()
    two = SessionEngine.open(db, reg.token, resources=res)
    return one, two


def _to_queries(eng: SessionEngine):
    while (step := eng.step()).kind != "target" or step.target.interface != "queries":
        if step.kind == "questionnaire":
            eng.submit_questionnaire(step.method, {i: 4 for i, _, _ in step.items}, {})
        else:
            t = step.target  # the square: miss (far corner) until the target ends
            eng.click((1.0, 1.0) if t.style[0] < 70 else (-1.0, -1.0), action_key=f"c{t.target_id}-{t.real_attempts}",
                      target_id=t.target_id)
    return step


def test_the_answer_is_recorded_against_the_pair_shown(db) -> None:
    one, two = _two_views(db, "Q01", "driving")
    step = _to_queries(one)
    shown = one.next_query()  # view one shows this pair; view two answers it first
    two.answer_query(0, action_key="other-view", target_id=step.target.target_id, pair=(shown.a, shown.b))
    now = one.next_query()
    assert (now.a, now.b) != (shown.a, shown.b)
    # main recorded view one's answer against the pair recomputed at write time (never shown to it)
    with pytest.raises(EngineError) as err:
        one.answer_query(1, action_key="view-one", target_id=step.target.target_id, pair=(shown.a, shown.b))
    assert err.value.kind == "stale_step"
    assert _count(db, m.Attempt.kind == "query") == 1
    rec = one.answer_query(1, action_key="view-one", target_id=step.target.target_id, pair=(now.a, now.b))
    assert rec.attempt.query == (now.a, now.b) and rec.attempt.choice == 1


def test_another_views_different_answer_under_the_same_key_is_stale(db) -> None:
    one, two = _two_views(db, "Q02", "driving")
    step = _to_queries(one)
    q = one.next_query()
    key = f"s{one.session_id}:t{step.target.target_id}:n0:query"
    first = one.answer_query(0, action_key=key, target_id=step.target.target_id, pair=(q.a, q.b))
    again = one.answer_query(0, action_key=key, target_id=step.target.target_id, pair=(q.a, q.b))
    assert again.duplicate and again.attempt.id == first.attempt.id  # a double click: one answer
    with pytest.raises(EngineError) as err:  # the other tab pressed B on the same page
        two.answer_query(1, action_key=key, target_id=step.target.target_id, pair=(q.a, q.b))
    assert err.value.kind == "stale_step"
    assert _count(db, m.Attempt.kind == "query") == 1


def test_another_views_click_at_another_point_is_stale(db) -> None:
    one, two = _two_views(db, "Q03", "driving")
    t = one.step().target
    if t.interface != "square":
        pytest.skip("this order starts with the queries")  # (the order is counterbalanced: P01 starts with pecan)
    key = f"s{one.session_id}:t{t.target_id}:n0:click"
    one.click((0.1, 0.2), action_key=key, target_id=t.target_id)
    assert one.click((0.1, 0.2), action_key=key, target_id=t.target_id).duplicate
    with pytest.raises(EngineError) as err:
        two.click((-0.5, 0.7), action_key=key, target_id=t.target_id)
    assert err.value.kind == "stale_step"


def test_another_views_slider_at_another_position_is_stale(db) -> None:
    one, two = _two_views(db, "R01", "robot")
    t = one.step().target
    key = f"s{one.session_id}:t{t.target_id}:n0:preview"
    one.slider(-0.2, t.task, True, action_key=key, target_id=t.target_id)
    assert one.slider(-0.2, t.task, True, action_key=key, target_id=t.target_id).duplicate
    with pytest.raises(EngineError) as err:
        two.slider(0.6, t.task, True, action_key=key, target_id=t.target_id)
    assert err.value.kind == "stale_step"
    assert _count(db) == 1


def test_a_second_views_different_final_answers_are_refused(db) -> None:
    one, two = _two_views(db, "R02", "robot")
    for _ in range(100):
        step = one.step()
        if step.kind == "final":
            break
        if step.kind == "questionnaire":
            one.submit_questionnaire(step.method, {i: 4 for i, _, _ in step.items}, {})
        else:
            t = step.target
            one.slider(1.0, t.task, False, action_key=f"x{t.target_id}-{t.real_attempts}", target_id=t.target_id)
    one.submit_final(step.choices[0], "first view")
    one.submit_final(step.choices[0], "first view")  # a double submit changes nothing and is no error
    with pytest.raises(EngineError) as err:  # main: silently discarded, the page said "Thank you!"
        two.submit_final(step.choices[1], "second view")
    assert err.value.kind == "already_submitted"
    _, stored = questionnaires.questionnaire_answers(db, one.session_id, "final")
    assert stored == {"preferred_method": step.choices[0], "comments": "first view"}
