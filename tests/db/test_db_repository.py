"""Repository behaviour on SQLite and PostgreSQL: registration, blocks, attempts, answers."""

from __future__ import annotations

import datetime as dt

import pytest
from sqlalchemy import func, select

from db import repository as repo
from db.models import Attempt, Participant, QuestionnaireAnswer, Session
from db.repository import OutcomeIn
from db.session import session_scope


@pytest.fixture
def session_id(engine) -> int:
    repo.ensure_study(engine, "robot", "Study 1", ["pecan", "segma"])
    return repo.register_participant(engine, "R01", "robot").session_id


@pytest.fixture
def target_id(engine, session_id: int) -> int:
    block = repo.start_block(engine, session_id, "pecan", 0, "test")
    return repo.add_target(engine, block, 0, "place_cup", 30.0, None, 3.0, None, 3, True)


def _count(engine, model) -> int:
    with session_scope(engine, read_only=True) as s:
        return s.scalar(select(func.count()).select_from(model))


def test_register_assigns_alternating_orders_and_tokens(engine) -> None:
    repo.ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"])
    regs = [repo.register_participant(engine, f"D{i:02d}", "driving") for i in range(4)]
    assert [r.condition_order for r in regs] == [["pecan", "aprel"], ["aprel", "pecan"]] * 2
    assert [r.enrollment_index for r in regs] == [0, 1, 2, 3]
    assert len({r.token for r in regs}) == 4
    found = repo.get_session_by_token(engine, regs[2].token)
    assert found.participant.code == "D02" and found.study_id == "driving"
    assert found.created_at.tzinfo is not None  # timestamps come back aware (UTC)
    assert repo.get_session_by_token(engine, "no-such-token") is None


def test_seed_is_derived_from_code_unless_given(engine) -> None:
    a = repo.register_participant(engine, "S01", "driving", conditions=["pecan", "aprel"])
    b = repo.register_participant(engine, "S02", "driving", seed=42)
    assert a.seed == repo.derive_seed("driving", "S01") and b.seed == 42


def test_withdrawal_rebalances_next_enrollment(engine) -> None:
    repo.ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"])
    for code in ("W1", "W2", "W3", "W4"):
        repo.register_participant(engine, code, "driving")
    repo.withdraw_participant(engine, "W1")
    repo.withdraw_participant(engine, "W3")  # both on order 0
    assert repo.register_participant(engine, "W5", "driving").order_index == 0
    assert repo.register_participant(engine, "W6", "driving").order_index == 0
    statuses = {s.participant.code: s.status for s in repo.list_sessions(engine, "driving")}
    assert statuses["W1"] == "withdrawn" and statuses["W2"] == "registered"


def test_three_conditions_use_williams_rows(engine) -> None:
    repo.ensure_study(engine, "three", "Three methods", ["a", "b", "c"])
    orders = [repo.register_participant(engine, f"T{i}", "three").condition_order for i in range(6)]
    assert len({tuple(o) for o in orders}) == 6  # 2n rows for odd n, each used once


def test_duplicate_code_and_unknown_study_write_nothing(engine, session_id: int) -> None:
    with pytest.raises(ValueError, match="'R01' already exists"):
        repo.register_participant(engine, "R01", "robot")
    with pytest.raises(ValueError, match="unknown study 'nope'.*robot"):
        repo.register_participant(engine, "R02", "nope")
    with pytest.raises(ValueError, match="invalid participant code"):
        repo.register_participant(engine, "jane doe@example.org", "robot")
    assert _count(engine, Participant) == 1 and _count(engine, Session) == 1


def test_changing_conditions_of_a_running_study_is_refused(engine, session_id: int) -> None:
    with pytest.raises(ValueError, match="refusing to change"):
        repo.ensure_study(engine, "robot", "Study 1", ["segma", "pecan", "x"])
    repo.ensure_study(engine, "robot", "Study 1 (renamed)", ["pecan", "segma"])


def test_blocks_and_targets_are_idempotent(engine, session_id: int) -> None:
    b1 = repo.start_block(engine, session_id, "pecan", 0, "practice")
    assert repo.start_block(engine, session_id, "pecan", 0, "practice") == b1
    t1 = repo.add_target(engine, b1, 0, None, 70.0, 20.0, 15.0, 5.0, 10, False)
    assert repo.add_target(engine, b1, 0, None, 70.0, 20.0, 15.0, 5.0, 10, False) == t1
    assert [t.id for t in repo.list_targets(engine, b1)] == [t1]
    with pytest.raises(ValueError, match="not a condition"):
        repo.start_block(engine, session_id, "aprel", 1, "test")
    with pytest.raises(ValueError, match="block kind"):
        repo.start_block(engine, session_id, "pecan", 0, "warmup")
    with pytest.raises(ValueError, match="tol_1 must be > 0"):
        repo.add_target(engine, b1, 1, None, 70.0, 20.0, 0.0, 5.0, 10, False)
    repo.finish_block(engine, b1, skipped=True)
    assert repo.list_blocks(engine, session_id)[0].skipped is True


def test_attempts_are_numbered_and_capped(engine, target_id: int) -> None:
    out = OutcomeIn("place_cup", 31.0, None, 1.0, 0.5, True)
    preview = repo.record_attempt(engine, target_id, "preview", False, task="place_cup",
                                  latent=(0.2, None), outcomes=[out])
    recs = [repo.record_attempt(engine, target_id, "slider", True, latent=(0.1 * i, None),
                                style_error=1.0, success=False) for i in range(3)]
    assert preview.number == 1 and [r.number for r in recs] == [2, 3, 4]
    assert [r.real_attempts for r in recs] == [1, 2, 3]
    with pytest.raises(ValueError, match="used all 3 real attempts"):
        repo.record_attempt(engine, target_id, "slider", True, latent=(0.5, None))
    # previews are not capped
    assert repo.record_attempt(engine, target_id, "preview", False, latent=(0.5, None)).number == 5
    rows = repo.list_attempts(engine, target_id)
    assert rows[0].outcomes[0].achieved_style_1 == 31.0 and rows[0].outcomes[0].task_error == 0.5


def test_double_submit_returns_the_first_row(engine, target_id: int) -> None:
    shown = dt.datetime(2026, 1, 1, 12, 0, tzinfo=dt.timezone(dt.timedelta(hours=2)))
    first = repo.record_attempt(engine, target_id, "slider", True, latent=(0.3, None),
                                action_key="click-1", shown_at=shown, decision_time_ms=812.5)
    again = repo.record_attempt(engine, target_id, "slider", True, latent=(0.9, None),
                                action_key="click-1")
    assert again.duplicate and not first.duplicate
    assert again.attempt_id == first.attempt_id and again.number == first.number
    assert _count(engine, Attempt) == 1
    stored = repo.list_attempts(engine, target_id)[0]
    assert stored.latent_1 == 0.3
    assert stored.shown_at == dt.datetime(2026, 1, 1, 10, 0, tzinfo=dt.timezone.utc)
    repo.finish_target(engine, target_id, "succeeded")
    # the double submit of the attempt that finished the target still answers, not errors
    assert repo.record_attempt(engine, target_id, "slider", True, latent=(0.3, None),
                               action_key="click-1").duplicate


def test_attempt_on_finished_or_unknown_target_is_refused(engine, target_id: int) -> None:
    repo.finish_target(engine, target_id, "exhausted")
    repo.finish_target(engine, target_id, "exhausted")  # same status again: no-op
    with pytest.raises(ValueError, match="already finished \\(exhausted\\)"):
        repo.record_attempt(engine, target_id, "slider", True, latent=(0.1, None))
    with pytest.raises(ValueError, match="already finished"):
        repo.finish_target(engine, target_id, "succeeded")
    with pytest.raises(ValueError, match="unknown target id 999"):
        repo.record_attempt(engine, 999, "slider", True, latent=(0.1, None))
    assert _count(engine, Attempt) == 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(kind="query", query=(3, None), choice=0), "query indices"),
        (dict(kind="query", query=(3, 4), choice=2), "choice must be 0"),
        (dict(kind="click", latent=(float("nan"), 0.0)), "finite number"),
        (dict(kind="jump", latent=(0.0, 0.0)), "attempt kind"),
        (dict(kind="click"), "needs the latent point"),
        (dict(kind="click", latent=(0.0, 0.0), details={"x": object()}), "JSON"),
        (dict(kind="click", latent=(0.0, 0.0),
              outcomes=[OutcomeIn("highway", 1.0, 2.0, 0.1, None, True)] * 2), "repeat a task"),
    ],
)
def test_bad_attempt_input_is_named(engine, target_id: int, kwargs: dict, message: str) -> None:
    kwargs = dict(kwargs)
    kind = kwargs.pop("kind")
    with pytest.raises(ValueError, match=message):
        repo.record_attempt(engine, target_id, kind, True, **kwargs)
    assert _count(engine, Attempt) == 0


def test_query_attempts_store_pair_and_choice(engine, session_id: int) -> None:
    repo.ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"])
    sid = repo.register_participant(engine, "Q01", "driving").session_id
    block = repo.start_block(engine, sid, "aprel", 1, "test")
    tid = repo.add_target(engine, block, 0, None, 70.0, 20.0, 15.0, 5.0, None, False)
    outs = [{"task": t, "style_1": 71.0, "style_2": 18.0, "style_error": 2.2,
             "task_error": None, "within_tolerance": True} for t in ("highway", "intersection")]
    rec = repo.record_attempt(engine, tid, "query", True, query=(12, 140), choice=1,
                              outcomes=outs, success=True)
    row = repo.list_attempts(engine, tid)[0]
    assert (row.query_a, row.query_b, row.choice, row.success) == (12, 140, 1, True)
    assert sorted(o.task for o in row.outcomes) == ["highway", "intersection"]
    assert rec.outcomes[0].style_1 == 71.0


def test_questionnaire_values_checked_before_writing(engine, session_id: int) -> None:
    scales = {"easy_1": "easy", "easy_2": "easy"}
    with pytest.raises(ValueError, match="'easy_2' is 8, outside the Likert range 1-7"):
        repo.save_questionnaire(engine, session_id, "pecan", {"easy_1": 5, "easy_2": 8}, scales)
    with pytest.raises(ValueError, match="integer 1-7"):
        repo.save_questionnaire(engine, session_id, "pecan", {"easy_1": True}, scales)
    assert _count(engine, QuestionnaireAnswer) == 0
    assert repo.save_questionnaire(engine, session_id, "pecan", {"easy_1": 5, "easy_2": 2}, scales) == 2
    repo.save_questionnaire(engine, session_id, "pecan", {"easy_1": 6}, scales)  # resubmit
    with session_scope(engine, read_only=True) as s:
        values = dict(s.execute(select(QuestionnaireAnswer.item_id, QuestionnaireAnswer.value)).all())
    assert values == {"easy_1": 6, "easy_2": 2}


def test_open_answers_events_status_and_step(engine, session_id: int) -> None:
    repo.save_open_answer(engine, session_id, "final", "preferred", "pecan")
    repo.save_open_answer(engine, session_id, "final", "preferred", "segma")
    event_id = repo.log_event(engine, "page_shown", "consent", session_id, {"step": 1})
    assert isinstance(event_id, int)
    with pytest.raises(ValueError, match="unknown session id 77"):
        repo.log_event(engine, "error", session_id=77)
    repo.set_session_status(engine, session_id, "in_progress")
    repo.set_current_step(engine, session_id, "pecan/test/target-0")
    repo.set_session_status(engine, session_id, "completed")
    with pytest.raises(ValueError, match="session status"):
        repo.set_session_status(engine, session_id, "paused")
    s = repo.list_sessions(engine, "robot")[0]
    assert s.current_step == "pecan/test/target-0" and s.started_at <= s.ended_at


def test_delete_participant_removes_everything(engine, target_id: int) -> None:
    repo.record_attempt(engine, target_id, "slider", True, latent=(0.1, None),
                        outcomes=[OutcomeIn("place_cup", 30.5, None, 0.5, 0.2, True)])
    repo.delete_participant(engine, "R01")
    assert _count(engine, Participant) == 0 and _count(engine, Attempt) == 0
    with pytest.raises(ValueError, match="unknown participant code 'R01'"):
        repo.withdraw_participant(engine, "R01")
