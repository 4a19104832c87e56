"""The session engine on fakes: complete sessions, resume from the database, limits, errors."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import func, select

from db import models as m
from db import enrollment
from db.models import utcnow
from db.session import init_db, session_scope
from study.engine import EngineError, SessionEngine, planner
from study.protocols import load_protocol
from study_fakes import fake_driving_resources, fake_robot_resources


@pytest.fixture()
def db(tmp_path: Path):
    engine = init_db(f"sqlite:///{tmp_path / 'engine.sqlite'}")
    for sid in ("robot", "driving", "followup"):
        p = load_protocol(sid)
        enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    yield engine
    engine.dispose()


def _count(engine, model, *where) -> int:
    with session_scope(engine, read_only=True) as s:
        return s.scalar(select(func.count()).select_from(model).where(*where))


def _errors(engine, reason: str) -> int:
    with session_scope(engine, read_only=True) as s:
        rows = s.scalars(select(m.Event).where(m.Event.kind == "error")).all()
        return sum(1 for e in rows if (e.payload or {}).get("reason") == reason)


def _open(engine, code: str, study: str, res=None, **kw) -> SessionEngine:
    reg = enrollment.register_participant(engine, code, study, now=utcnow())
    res = res or (fake_robot_resources() if study == "robot" else fake_driving_resources(grid=(6, 5)))
    return SessionEngine.open(engine, reg.token, resources=res, **kw), reg.token


def _z_for(style, task_offset: float = 1.5) -> tuple[float, float]:
    """Invert the fake driving model (aim between the two tasks' offsets)."""
    return ((style[0] - 70.0 - task_offset) / 30.0, (style[1] - 20.0) / 10.0)


def _answer_all(eng: SessionEngine, step) -> None:
    answers = {item: 5 for item, _, _ in step.items}
    eng.submit_questionnaire(step.method, answers, {q: "fine" for q, _ in step.open_questions})


def _play(eng: SessionEngine, max_actions: int = 200) -> list[str]:
    """Drive a session to the end with a competent scripted participant; returns the step ids."""
    seen = []
    for _ in range(max_actions):
        step = eng.step()
        seen.append(step.id)
        if step.kind == "consent":
            eng.accept_consent()
        elif step.kind == "instructions":
            eng.finish_instructions()
        elif step.kind == "target":
            t = step.target
            if t.block_kind == "practice":
                eng.skip_practice()
            elif t.interface == "square":
                eng.click(_z_for(t.style), action_key=f"{step.id}-{t.real_attempts}")
            elif t.interface == "slider":
                v = (t.style[0] - 20.5 - (2.0 if step.method == "segma" else 0.0)) / 15.0
                if t.preview_allowed and t.previews == 0:
                    eng.slider(v, t.task, True, action_key=f"{step.id}-p")
                else:
                    eng.slider(v, t.task, False, action_key=f"{step.id}-x{t.real_attempts}")
            else:
                q = eng.next_query()
                d = [np.hypot((s[0] - t.style[0]) / 60, (s[1] - t.style[1]) / 20) for s in (q.style_a, q.style_b)]
                eng.answer_query(int(d[1] < d[0]), action_key=f"{step.id}-{t.real_attempts}")
        elif step.kind == "questionnaire":
            _answer_all(eng, step)
        elif step.kind == "final":
            eng.submit_final(step.choices[0], "thanks")
        elif step.kind == "done":
            return seen
    raise AssertionError(f"session did not finish: {seen[-5:]}")


@pytest.mark.parametrize("study", ["robot", "driving", "followup"])
def test_complete_session_leaves_consistent_rows(db, study) -> None:
    eng, _ = _open(db, "P01", study)
    seen = _play(eng)
    p = load_protocol(study)
    assert seen[0] == "consent" and seen[-1] == "done"
    order = eng.state.condition_order
    # methods are visited in the counterbalanced order, questionnaire after each method
    q_idx = [seen.index(f"questionnaire/{meth}") for meth in order]
    assert q_idx == sorted(q_idx)
    with session_scope(db, read_only=True) as s:
        targets = s.scalars(select(m.Target).join(m.Block).where(m.Block.kind == "test")).all()
        assert len(targets) == len(order) * p.n_targets
        assert all(t.status in ("succeeded", "exhausted") and t.attempts for t in targets)
        for t in targets:
            real = [a for a in t.attempts if a.is_real]
            assert p.attempt_limit is None or len(real) <= p.attempt_limit
            for a in t.attempts:
                assert a.outcomes, "every attempt has its per-task outcomes"
        sess = s.scalars(select(m.Session)).one()
        assert sess.status == "completed" and sess.current_step == "done"
    n_items = len(eng.step().items) or None
    assert _count(db, m.QuestionnaireAnswer) == len(order) * len(planner._questionnaire_step(eng.state, eng.protocol, eng.instrument, 0, order[0]).items)
    assert n_items is None
    assert _count(db, m.OpenAnswer, m.OpenAnswer.method == "final") == 2


def test_click_scores_both_tasks_and_success_ends_target(db) -> None:
    eng, _ = _open(db, "P02", "driving")
    eng.accept_consent(); eng.finish_instructions()
    step = eng.step()
    t = step.target
    assert t.interface == "square" and t.limit == 30 and t.history == ()
    far = eng.click((-t.style[0] / 100, 1.0), action_key="k1")
    assert not far.success and far.target_status == "open" and len(far.outcomes) == 2
    assert {o.task for o in far.outcomes} == {"highway", "intersection"}
    assert set(far.trajectories) == {"highway", "intersection"}
    hit = eng.click(_z_for(t.style), action_key="k2",
                    shown_at=dt.datetime.now(dt.timezone.utc) - dt.timedelta(seconds=2))
    assert hit.success and hit.target_status == "succeeded" and hit.number == 2
    with session_scope(db, read_only=True) as s:
        a = s.scalars(select(m.Attempt).where(m.Attempt.action_key == "k2")).one()
        assert a.decision_time_ms >= 2000 and a.latent_1 == pytest.approx(_z_for(t.style)[0])
        assert len(a.outcomes) == 2 and all(o.within_tolerance for o in a.outcomes)
    assert eng.step().id != step.id  # moved on


def test_double_submit_records_one_attempt(db) -> None:
    eng, _ = _open(db, "P03", "driving")
    eng.accept_consent(); eng.finish_instructions()
    first = eng.click((0.9, 0.9), action_key="same")
    again = eng.click((0.9, 0.9), action_key="same")
    assert again.duplicate and again.attempt_id == first.attempt_id
    assert _count(db, m.Attempt) == 1
    eng.accept_consent()  # a repeated consent click is harmless
    assert _count(db, m.Event, m.Event.kind == "consent_accepted") == 1


def test_resume_from_database_same_step_and_same_query(db) -> None:
    eng, token = _open(db, "P04", "driving")
    eng.accept_consent(); eng.finish_instructions()
    # go to the APReL block whichever order was assigned
    while (step := eng.step()).kind != "target" or step.target.interface != "queries":
        if step.kind == "questionnaire":
            _answer_all(eng, step)
        else:
            eng.click(_z_for(step.target.style), action_key=f"c{step.target.real_attempts}")
    q1 = eng.next_query()
    eng.answer_query(0, action_key="a1")
    q2 = eng.next_query()
    before = eng.step()
    # a new process: only the database is shared
    again = SessionEngine.open(db, token, resources=fake_driving_resources(grid=(6, 5)))
    after = again.step()
    assert after.id == before.id and after.target.history == before.target.history
    q2b = again.next_query()
    assert (q2b.a, q2b.b) == (q2.a, q2.b) and (q1.a, q1.b) != (q2.a, q2.b)
    assert _count(db, m.Attempt, m.Attempt.kind == "query") == 1


def test_robot_limits_previews_and_backend(db) -> None:
    res = fake_robot_resources()
    eng, _ = _open(db, "P05", "robot", res=res)
    eng.accept_consent(); eng.finish_instructions()
    step = eng.step()
    t = step.target
    assert t.task == "handover_plate" and t.preview_allowed and t.limit == 3
    with pytest.raises(EngineError, match="not 'place_cup'"):
        eng.slider(0.0, "place_cup", True, action_key="w")
    pv = eng.slider(-1.0, t.task, True, action_key="p1")
    assert not pv.is_real and pv.kind == "preview" and res.backend.executions == 0
    for i in range(3):
        r = eng.slider(-1.0 if t.style[0] > 12 else 1.0, t.task, False, action_key=f"x{i}")
    assert res.backend.executions == 3 and r.target_status == "exhausted" and r.number == 4
    assert eng.step().target.task == "place_cup"
    # play on to Pour Coffee: previews are refused there, with an event
    while eng.step().target.task != "pour_coffee":
        s2 = eng.step()
        eng.slider((s2.target.style[0] - 20.5 - (2.0 if s2.method == "segma" else 0)) / 15, s2.target.task, False,
                   action_key=f"ok{s2.id}")
    n = _count(db, m.Attempt)
    with pytest.raises(EngineError, match="Preview is not available"):
        eng.slider(0.0, "pour_coffee", True, action_key="nope")
    assert _count(db, m.Attempt) == n and _errors(db, "preview_disabled") == 1


def test_practice_timer_and_skip(db) -> None:
    t0 = dt.datetime(2026, 1, 1, tzinfo=dt.timezone.utc)
    now = [t0]
    eng, _ = _open(db, "P06", "followup", clock=lambda: now[0])
    eng.accept_consent(); eng.finish_instructions()
    step = eng.step()
    t = step.target
    assert t.block_kind == "practice" and t.limit is None
    first_method = step.method
    with session_scope(db, read_only=True) as s:
        started = s.scalars(select(m.Block.started_at)).one()
    assert started == t0  # the block starts at the engine's clock, not the wall clock
    now[0] = t0 + dt.timedelta(seconds=100)
    assert eng.step().target.practice_remaining_s == 500.0
    if t.interface == "square":
        r = eng.click(_z_for(t.style), action_key="pr1")
        assert r.success and eng.step().target.index == 1  # a new practice target follows
    now[0] = t0 + dt.timedelta(seconds=601)
    step = eng.step()
    assert step.target.block_kind == "test" and step.method == first_method
    step = eng.step()
    while step.kind == "target" and step.target.block_kind == "test":
        t = step.target
        if t.interface == "square":
            eng.click(_z_for(t.style), action_key=f"t{step.id}{t.real_attempts}")
        else:
            eng.answer_query(0, action_key=f"t{step.id}{t.real_attempts}")
        step = eng.step()
    assert step.kind == "questionnaire"
    now[0] = t0 + dt.timedelta(hours=1)
    _answer_all(eng, step)
    step = eng.step()
    assert step.target.block_kind == "practice" and step.target.practice_remaining_s == 600.0
    eng.skip_practice()
    assert eng.step().target.block_kind == "test"
    with session_scope(db, read_only=True) as s:
        assert s.scalars(select(m.Block.skipped).where(m.Block.kind == "practice")).all() == [False, True]
        ends = s.scalars(select(m.Block.ended_at).where(m.Block.kind == "practice").order_by(m.Block.id)).all()
    assert ends == [t0 + dt.timedelta(seconds=601), t0 + dt.timedelta(hours=1)]


def test_a_fake_clock_gives_exact_decision_times_and_timestamps(db) -> None:
    """One clock reading per action stamps every row it writes; decision time = now - shown_at."""
    t0 = dt.datetime(2026, 5, 4, 10, 0, tzinfo=dt.timezone.utc)
    now = [t0]
    eng, _ = _open(db, "P20", "driving", clock=lambda: now[0])
    eng.accept_consent()
    now[0] = t0 + dt.timedelta(seconds=30)
    eng.finish_instructions()
    step = eng.step()
    shown = now[0] + dt.timedelta(seconds=1)
    now[0] = shown + dt.timedelta(milliseconds=2345)
    res = eng.click(_z_for(step.target.style), action_key="exact-1", shown_at=shown)
    assert res.attempt.decision_time_ms == 2345.0 and res.attempt.acted_at == now[0]
    assert res.attempt.shown_at == shown
    with session_scope(db, read_only=True) as s:
        a = s.scalars(select(m.Attempt).where(m.Attempt.action_key == "exact-1")).one()
        assert (a.decision_time_ms, a.acted_at, a.shown_at) == (2345.0, now[0], shown)
        target = s.get(m.Target, a.target_id)
        assert target.status == "succeeded" and target.finished_at == now[0]
        assert target.created_at == t0 + dt.timedelta(seconds=30)
        sess = s.scalars(select(m.Session)).one()
        assert sess.started_at == t0
        kinds = dict(s.execute(select(m.Event.kind, m.Event.created_at).where(m.Event.session_id == sess.id)).all())
        assert kinds == {"consent_accepted": t0, "instructions_finished": t0 + dt.timedelta(seconds=30)}
    # the experimenter-facing duplicate: same key, nothing new, the recorded times
    again = eng.click(_z_for(step.target.style), action_key="exact-1")
    assert again.duplicate and again.attempt == res.attempt
    with pytest.raises(EngineError, match="out of date"):  # the same key at another point: another view's
        eng.click((0.0, 0.0), action_key="exact-1")


def test_bad_input_is_refused_with_an_event_and_progress_untouched(db, monkeypatch) -> None:
    with pytest.raises(EngineError, match="not valid"):
        SessionEngine.open(db, "not-a-token", resources=fake_driving_resources(grid=(6, 5)))
    assert _errors(db, "bad_token") == 1
    eng, token = _open(db, "P07", "driving")
    with pytest.raises(EngineError, match="not available now"):
        eng.click((0, 0), action_key="early")
    eng.accept_consent(); eng.finish_instructions()
    before = eng.step()
    for z in [(1.5, 0.0), (np.nan, 0.0), (0.1,)]:
        with pytest.raises(EngineError, match="outside the square"):
            eng.click(z, action_key=None)
    assert _errors(db, "outside_square") == 3 and _count(db, m.Attempt) == 0
    assert eng.step() == before
    with pytest.raises(EngineError, match="not shown now"):
        eng.submit_final("pecan")
    with pytest.raises(EngineError, match="not shown now"):
        eng.submit_questionnaire("pecan", {})

    def boom(protocol, code):
        raise ValueError("data/models/driving_pecan.pt: not a checkpoint")

    e2 = SessionEngine.open(db, token, resources=boom)
    with pytest.raises(EngineError, match="could not be loaded: .*not a checkpoint"):
        e2.click((0.0, 0.0), action_key="m1")
    assert _errors(db, "models") == 1 and eng.step() == before


def test_unknown_protocol_and_withdrawn(db) -> None:
    enrollment.ensure_study(db, "ghost", "A study without a protocol file", ["pecan", "aprel"], now=utcnow())
    reg = enrollment.register_participant(db, "G01", "ghost", now=utcnow())
    with pytest.raises(EngineError, match="unknown study 'ghost'"):
        SessionEngine.open(db, reg.token)
    assert _errors(db, "protocol") == 1
    eng, _ = _open(db, "P08", "driving")
    eng.accept_consent()
    enrollment.withdraw_participant(db, "P08", now=utcnow())
    assert eng.step().kind == "withdrawn"
    with pytest.raises(EngineError):
        eng.finish_instructions()


def test_questionnaire_validation_names_items(db) -> None:
    eng, _ = _open(db, "P09", "robot")
    seen = []
    while (step := eng.step()).kind != "questionnaire":
        seen.append(step.id)
        if step.kind == "consent":
            eng.accept_consent()
        elif step.kind == "instructions":
            eng.finish_instructions()
        else:
            eng.slider(1.0, step.target.task, False, action_key=f"{step.id}-{step.target.real_attempts}")
    answers = {item: 4 for item, _, _ in step.items}
    answers[step.items[0][0]] = 9
    with pytest.raises(EngineError, match=step.items[0][0]):
        eng.submit_questionnaire(step.method, answers)
    assert _count(db, m.QuestionnaireAnswer) == 0 and _errors(db, "bad_answers") == 1
    answers[step.items[0][0]] = 4
    eng.submit_questionnaire(step.method, answers)
    eng.submit_questionnaire(step.method, answers)  # double submit: ignored
    assert _count(db, m.QuestionnaireAnswer) == len(step.items)


def test_targets_are_seeded_per_participant_and_away_from_demos(db) -> None:
    styles = {}
    for code in ("S1", "S2"):
        eng, _ = _open(db, code, "followup")
        eng.accept_consent(); eng.finish_instructions(); eng.skip_practice()
        with session_scope(db, read_only=True) as s:
            rows = s.execute(select(m.Target.target_style_1, m.Target.target_style_2).join(m.Block).join(m.Session)
                             .join(m.Participant).where(m.Participant.code == code, m.Block.kind == "test")).all()
        styles[code] = rows
        for sp, gap in rows:
            assert 46 <= sp <= 94 and 12 <= gap <= 28
    assert styles["S1"] != styles["S2"] and len(styles["S1"]) == 4


def test_motion_the_robot_refuses_is_recorded_not_crashed(db) -> None:
    res = fake_robot_resources()

    def refuse(path, task):
        raise ValueError("joint_path row 7: joint3 is outside its limits")

    res.backend.execute = refuse
    eng, _ = _open(db, "P10", "robot", res=res)
    eng.accept_consent(); eng.finish_instructions()
    t = eng.step().target
    r = eng.slider(0.5, t.task, False, action_key="refused-1")
    assert r.is_real and not r.success and r.outcomes == () and "outside its limits" in r.details["refused"]
    assert eng.step().target.real_attempts == 1


def test_contacts_of_an_executed_motion_are_kept_with_the_attempt(db) -> None:
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class Touching:
        executed_path: np.ndarray
        style_cm: float
        task_error_cm: float
        contacts: tuple = ("plate-user",)
        contact_details: tuple = ("the carried plate touched the user at waypoint 9.0",)

    res = fake_robot_resources()
    eng, _ = _open(db, "P11", "robot", res=res)
    eng.accept_consent(); eng.finish_instructions()
    t = eng.step().target
    plain = eng.slider(0.9, t.task, False, action_key="plain-1")  # the fake backend touches nothing
    assert plain.details is None and not plain.success
    res.backend.execute = lambda path, task: Touching(np.asarray(path), float(path[0, 0]) + 0.5, 1.0)
    r = eng.slider(0.5, t.task, False, action_key="touch-1")
    assert r.is_real and r.outcomes and r.details == {"contacts": ["the carried plate touched the user at waypoint 9.0"]}
    with session_scope(db, read_only=True) as s:
        stored = s.execute(select(m.Attempt.details).where(m.Attempt.action_key == "touch-1")).scalar_one()
    assert stored == {"contacts": ["the carried plate touched the user at waypoint 9.0"]}


def test_the_attempt_limit_is_told_by_its_type_not_its_text(db, monkeypatch) -> None:
    """A refused attempt is stale when db raised AttemptLimitReached, whatever its message; a
    ValueError that merely mentions "real attempts" is an ordinary refusal (issue 36)."""
    from db import errors, recording

    eng, _ = _open(db, "P40", "driving")
    eng.accept_consent(); eng.finish_instructions()
    limit = errors.AttemptLimitReached(1, 30)
    limit.args = ("no text to match",)

    def raising(exc):
        def record(*args, **kwargs):
            raise exc
        return record

    monkeypatch.setattr(recording, "record_attempt", raising(limit))
    with pytest.raises(EngineError) as stale:
        eng.click((0.9, 0.9), action_key="x")
    assert stale.value.kind == "stale_step"
    monkeypatch.setattr(recording, "record_attempt", raising(ValueError("target 1 has used all 30 real attempts")))
    with pytest.raises(EngineError) as other:
        eng.click((0.9, 0.9), action_key="y")
    assert other.value.kind == "refused"
    assert _count(db, m.Attempt) == 0
