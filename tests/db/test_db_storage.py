"""Storage behaviour on SQLite and PostgreSQL: registration, blocks, attempts, answers, state, errors."""

from __future__ import annotations

import datetime as dt

import pytest
from sqlalchemy import func, select

from db import enrollment, event_log, questionnaires, recording, study_sessions
from db.models import Attempt as AttemptRow
from db.models import Participant, QuestionnaireAnswer, Session, Target
from db.session import session_scope
from db.values import Attempt, NewTarget, Outcome, target_end_status

T0 = dt.datetime(2026, 3, 1, 9, 0, tzinfo=dt.timezone.utc)


def at(seconds: float) -> dt.datetime:
    """A fixed instant `seconds` after T0 (every write gets an explicit now)."""
    return T0 + dt.timedelta(seconds=seconds)


def cup(limit=3, preview=True, index=0) -> NewTarget:
    return NewTarget(index=index, task="place_cup", style=(30.0,), tolerance=(3.0,), limit=limit, preview_allowed=preview)


def drive(index=0, limit=10) -> NewTarget:
    return NewTarget(index=index, task=None, style=(70.0, 20.0), tolerance=(15.0, 5.0), limit=limit, preview_allowed=False)


def slider(v: float, **kw) -> Attempt:
    return Attempt(kind="slider", is_real=True, latent=(v, None), **kw)


@pytest.fixture
def session_id(engine) -> int:
    enrollment.ensure_study(engine, "robot", "Study 1", ["pecan", "segma"], now=T0)
    return enrollment.register_participant(engine, "R01", "robot", now=T0).session_id


@pytest.fixture
def target_id(engine, session_id: int) -> int:
    block = recording.start_block(engine, session_id, "pecan", 0, "test", now=at(1))
    return recording.add_target(engine, block, cup(), now=at(1))


def _count(engine, model) -> int:
    with session_scope(engine, read_only=True) as s:
        return s.scalar(select(func.count()).select_from(model))


def test_register_assigns_alternating_orders_and_tokens(engine) -> None:
    enrollment.ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"], now=T0)
    regs = [enrollment.register_participant(engine, f"D{i:02d}", "driving", now=at(i)) for i in range(4)]
    assert [r.condition_order for r in regs] == [["pecan", "aprel"], ["aprel", "pecan"]] * 2
    assert [r.enrollment_index for r in regs] == [0, 1, 2, 3]
    assert len({r.token for r in regs}) == 4
    found = study_sessions.get_session_by_token(engine, regs[2].token)
    assert found.code == "D02" and found.study_id == "driving"
    assert found.created_at == at(2)  # stamped with the caller's now, read back aware (UTC)
    assert study_sessions.get_session_by_token(engine, "no-such-token") is None
    assert study_sessions.session_id_for_token(engine, regs[1].token) == regs[1].session_id
    assert study_sessions.session_id_for_token(engine, "") is None


def test_every_write_needs_an_explicit_now(engine) -> None:
    with pytest.raises(TypeError, match="now"):
        enrollment.ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"])
    with pytest.raises(ValueError, match="now must be a datetime"):
        enrollment.ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"], now="09:00")
    # a naive now is taken as UTC
    enrollment.ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"], now=dt.datetime(2026, 3, 1, 9))
    reg = enrollment.register_participant(engine, "N01", "driving", now=at(5))
    assert study_sessions.get_session_by_token(engine, reg.token).created_at == at(5)


def test_seed_is_derived_from_code_unless_given(engine) -> None:
    a = enrollment.register_participant(engine, "S01", "driving", conditions=["pecan", "aprel"], now=T0)
    b = enrollment.register_participant(engine, "S02", "driving", seed=42, now=T0)
    assert a.seed == enrollment.derive_seed("driving", "S01") and b.seed == 42


def test_withdrawal_rebalances_next_enrollment(engine) -> None:
    enrollment.ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"], now=T0)
    for code in ("W1", "W2", "W3", "W4"):
        enrollment.register_participant(engine, code, "driving", now=T0)
    enrollment.withdraw_participant(engine, "W1", now=at(60))
    enrollment.withdraw_participant(engine, "W3", now=at(60))  # both on order 0
    assert enrollment.register_participant(engine, "W5", "driving", now=T0).order_index == 0
    assert enrollment.register_participant(engine, "W6", "driving", now=T0).order_index == 0
    sessions = {s.code: s for s in study_sessions.list_sessions(engine, "driving")}
    assert sessions["W1"].status == "withdrawn" and sessions["W2"].status == "registered"
    assert sessions["W1"].ended_at == at(60) and sessions["W1"].withdrawn_at == at(60)


def test_three_conditions_use_williams_rows(engine) -> None:
    enrollment.ensure_study(engine, "three", "Three methods", ["a", "b", "c"], now=T0)
    orders = [enrollment.register_participant(engine, f"T{i}", "three", now=T0).condition_order for i in range(6)]
    assert len({tuple(o) for o in orders}) == 6  # 2n rows for odd n, each used once


def test_duplicate_code_and_unknown_study_write_nothing(engine, session_id: int) -> None:
    with pytest.raises(ValueError, match="'R01' already exists"):
        enrollment.register_participant(engine, "R01", "robot", now=T0)
    with pytest.raises(ValueError, match="unknown study 'nope'.*robot"):
        enrollment.register_participant(engine, "R02", "nope", now=T0)
    with pytest.raises(ValueError, match="invalid participant code"):
        enrollment.register_participant(engine, "jane doe@example.org", "robot", now=T0)
    assert _count(engine, Participant) == 1 and _count(engine, Session) == 1


def test_changing_conditions_of_a_running_study_is_refused(engine, session_id: int) -> None:
    with pytest.raises(ValueError, match="refusing to change"):
        enrollment.ensure_study(engine, "robot", "Study 1", ["segma", "pecan", "x"], now=T0)
    enrollment.ensure_study(engine, "robot", "Study 1 (renamed)", ["pecan", "segma"], now=T0)


def test_blocks_and_targets_are_idempotent(engine, session_id: int) -> None:
    b1 = recording.start_block(engine, session_id, "pecan", 0, "practice", now=at(1))
    assert recording.start_block(engine, session_id, "pecan", 0, "practice", now=at(9)) == b1
    t1 = recording.add_target(engine, b1, drive(), now=at(2))
    assert recording.add_target(engine, b1, drive(), now=at(3)) == t1
    ids = recording.add_targets(engine, b1, [drive(0), drive(1), drive(2)], now=at(4))
    assert ids[0] == t1 and len(set(ids)) == 3
    assert [t.id for t in recording.list_targets(engine, b1)] == ids
    with pytest.raises(ValueError, match="not a condition"):
        recording.start_block(engine, session_id, "aprel", 1, "test", now=T0)
    with pytest.raises(ValueError, match="block kind"):
        recording.start_block(engine, session_id, "pecan", 0, "warmup", now=T0)
    bad = NewTarget(index=5, task=None, style=(70.0, 20.0), tolerance=(0.0, 5.0), limit=10, preview_allowed=False)
    with pytest.raises(ValueError, match=r"tolerance\[0\] must be > 0"):
        recording.add_target(engine, b1, bad, now=T0)
    with pytest.raises(ValueError, match="1 or 2 values"):
        recording.add_target(engine, b1, NewTarget(index=6, task=None, style=(1.0, 2.0, 3.0), tolerance=(1.0, 1.0, 1.0),
                                              limit=None, preview_allowed=False), now=T0)
    with pytest.raises(ValueError, match="indices repeat"):
        recording.add_targets(engine, b1, [drive(7), drive(7)], now=T0)
    recording.finish_block(engine, b1, skipped=True, now=at(30))
    block = recording.list_blocks(engine, session_id)[0]
    assert block.skipped is True and block.started_at == at(1) and block.ended_at == at(30)


def test_attempts_are_numbered_capped_and_close_their_target(engine, target_id: int) -> None:
    out = Outcome(task="place_cup", style=(31.0,), error=1.0, within=True, task_error=0.5)
    preview = recording.record_attempt(engine, target_id, Attempt(kind="preview", is_real=False, task="place_cup",
                                                             latent=(0.2, None), outcomes=(out,)), now=at(2))
    recs = [recording.record_attempt(engine, target_id, slider(0.1 * i, style_error=1.0, success=False), now=at(3 + i))
            for i in range(3)]
    assert preview.attempt.number == 1 and [r.attempt.number for r in recs] == [2, 3, 4]
    assert [r.real_attempts for r in recs] == [1, 2, 3]
    # the target-ending rule is applied in the write that met it
    assert [r.target_status for r in recs] == ["open", "open", "exhausted"]
    assert recording.get_target(engine, target_id).finished_at == at(5)
    with pytest.raises(ValueError, match="already finished \\(exhausted\\)"):
        recording.record_attempt(engine, target_id, slider(0.5), now=at(6))
    rows = recording.list_attempts(engine, target_id)
    assert rows[0].outcomes[0].style == (31.0,) and rows[0].outcomes[0].task_error == 0.5
    assert [r.acted_at for r in rows] == [at(2), at(3), at(4), at(5)]


def test_success_closes_the_target_and_previews_are_not_capped(engine, session_id: int) -> None:
    block = recording.start_block(engine, session_id, "pecan", 0, "test", now=T0)
    tid = recording.add_target(engine, block, cup(limit=1), now=T0)
    for i in range(3):
        assert recording.record_attempt(engine, tid, Attempt(kind="preview", is_real=False, latent=(0.1,)), now=T0).target_status == "open"
    rec = recording.record_attempt(engine, tid, slider(0.4, success=True), now=at(1))
    assert rec.target_status == "succeeded" and rec.real_attempts == 1 and rec.attempt.number == 4
    assert recording.get_target(engine, tid).status == "succeeded"


def test_decision_time_is_now_minus_shown_at(engine, target_id: int) -> None:
    shown = dt.datetime(2026, 3, 1, 11, 0, tzinfo=dt.timezone(dt.timedelta(hours=2)))  # = T0
    rec = recording.record_attempt(engine, target_id, slider(0.3, shown_at=shown), now=at(2.5))
    assert rec.attempt.decision_time_ms == 2500.0 and rec.attempt.shown_at == T0 and rec.attempt.acted_at == at(2.5)
    given = recording.record_attempt(engine, target_id, slider(0.3, shown_at=shown, decision_time_ms=812.5), now=at(9))
    assert given.attempt.decision_time_ms == 812.5  # given explicitly: kept
    early = recording.record_attempt(engine, target_id, slider(0.3, shown_at=at(10)), now=at(9))
    assert early.attempt.decision_time_ms == 0.0  # never negative


def test_double_submit_returns_the_first_row(engine, target_id: int) -> None:
    shown = dt.datetime(2026, 1, 1, 12, 0, tzinfo=dt.timezone(dt.timedelta(hours=2)))
    first = recording.record_attempt(engine, target_id, slider(0.3, action_key="click-1", shown_at=shown,
                                                          decision_time_ms=812.5), now=T0)
    again = recording.record_attempt(engine, target_id, slider(0.9, action_key="click-1"), now=at(1))
    assert again.duplicate and not first.duplicate
    assert again.attempt.id == first.attempt.id and again.attempt.number == first.attempt.number
    assert again.attempt.latent[0] == 0.3 and again.attempt.acted_at == T0
    assert _count(engine, AttemptRow) == 1
    assert recording.find_attempt(engine, "click-1") == again
    assert recording.find_attempt(engine, "click-2") is None
    stored = recording.list_attempts(engine, target_id)[0]
    assert stored.latent[0] == 0.3
    assert stored.shown_at == dt.datetime(2026, 1, 1, 10, 0, tzinfo=dt.timezone.utc)
    recording.finish_target(engine, target_id, "succeeded", now=at(2))
    # the double submit of the attempt that finished the target still answers, not errors
    dup = recording.record_attempt(engine, target_id, slider(0.3, action_key="click-1"), now=at(3))
    assert dup.duplicate and dup.target_status == "succeeded"


def test_action_key_of_another_target_is_refused(engine, session_id: int, target_id: int) -> None:
    block = recording.start_block(engine, session_id, "pecan", 0, "test", now=T0)
    other = recording.add_target(engine, block, cup(index=1), now=T0)
    recording.record_attempt(engine, target_id, slider(0.1, action_key="k"), now=T0)
    with pytest.raises(ValueError, match="already used on target"):
        recording.record_attempt(engine, other, slider(0.1, action_key="k"), now=T0)


def test_attempt_on_finished_or_unknown_target_is_refused(engine, target_id: int) -> None:
    recording.finish_target(engine, target_id, "exhausted", now=T0)
    recording.finish_target(engine, target_id, "exhausted", now=T0)  # same status again: no-op
    with pytest.raises(ValueError, match="already finished \\(exhausted\\)"):
        recording.record_attempt(engine, target_id, slider(0.1), now=T0)
    with pytest.raises(ValueError, match="already finished"):
        recording.finish_target(engine, target_id, "succeeded", now=T0)
    with pytest.raises(ValueError, match="unknown target id 999"):
        recording.record_attempt(engine, 999, slider(0.1), now=T0)
    assert _count(engine, AttemptRow) == 0


def test_settle_target_heals_an_unrecorded_end(engine, session_id: int) -> None:
    block = recording.start_block(engine, session_id, "pecan", 0, "test", now=T0)
    tid = recording.add_target(engine, block, cup(limit=2), now=T0)
    assert recording.settle_target(engine, tid, now=T0) == "open"
    with session_scope(engine) as s:  # an attempt written by an older version that did not close
        s.add(AttemptRow(target_id=tid, number=1, kind="slider", is_real=True, latent_1=0.0, success=True,
                         acted_at=T0))
    assert recording.settle_target(engine, tid, now=at(7)) == "succeeded"
    assert recording.get_target(engine, tid).finished_at == at(7)


def test_target_end_rule() -> None:
    assert target_end_status(True, 1, 10) == "succeeded"
    assert target_end_status(False, 9, 10) == "open"
    assert target_end_status(False, 10, 10) == "exhausted"
    assert target_end_status(None, 99, None) == "open"
    assert target_end_status(None, 10, 10, any_success=True) == "succeeded"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(kind="query", query=(3, None), choice=0), "query indices"),
        (dict(kind="query", query=(3, 4), choice=2), "choice must be 0"),
        (dict(kind="click", latent=(float("nan"), 0.0)), "finite number"),
        (dict(kind="jump", latent=(0.0, 0.0)), "attempt kind"),
        (dict(kind="click"), "needs the latent point"),
        (dict(kind="click", latent=(0.0, 0.0, 1.0)), "at most two"),
        (dict(kind="click", latent=(0.0, 0.0), details={"x": object()}), "JSON"),
        (dict(kind="click", latent=(0.0, 0.0),
              outcomes=(Outcome(task="highway", style=(1.0, 2.0), error=0.1, within=True),) * 2), "repeat a task"),
        (dict(kind="click", latent=(0.0, 0.0),
              outcomes=(Outcome(task="highway", style=(1.0, 2.0, 3.0), error=0.1, within=True),)), "1 or 2 values"),
        (dict(kind="click", latent=(0.0, 0.0), outcomes=({"task": "highway"},)), "Outcome values"),
    ],
)
def test_bad_attempt_input_is_named(engine, target_id: int, kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        recording.record_attempt(engine, target_id, Attempt(is_real=True, **kwargs), now=T0)
    assert _count(engine, AttemptRow) == 0


def test_query_attempts_store_pair_and_choice(engine, session_id: int) -> None:
    enrollment.ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"], now=T0)
    sid = enrollment.register_participant(engine, "Q01", "driving", now=T0).session_id
    block = recording.start_block(engine, sid, "aprel", 1, "test", now=T0)
    tid = recording.add_target(engine, block, drive(limit=None), now=T0)
    outs = tuple(Outcome(task=t, style=(71.0, 18.0), error=2.2, within=True) for t in ("highway", "intersection"))
    rec = recording.record_attempt(engine, tid, Attempt(kind="query", is_real=True, query=(12, 140), choice=1,
                                                   outcomes=outs, success=True), now=T0)
    row = recording.list_attempts(engine, tid)[0]
    assert (row.query, row.choice, row.success) == ((12, 140), 1, True)
    assert row.outcomes[0].style == (71.0, 18.0)
    assert sorted(o.task for o in row.outcomes) == ["highway", "intersection"]
    assert rec.attempt.outcomes == outs and rec.attempt.latent == (None, None)


def test_session_state_reads_back_what_was_written(engine, session_id: int, target_id: int) -> None:
    out = Outcome(task="place_cup", style=(31.0,), error=1.0, within=True, task_error=0.5)
    written = slider(0.2, task="place_cup", outcomes=(out,), success=True, style_error=1.0, task_error=0.5,
                     action_key="a1", details={"contacts": []}, shown_at=at(1))
    recording.record_attempt(engine, target_id, written, now=at(3))
    event_log.log_event(engine, "consent_accepted", session_id=session_id, now=T0)
    questionnaires.save_questionnaire(engine, session_id, "pecan", {"easy_1": 5}, {"easy_1": "easy"}, now=T0)
    questionnaires.save_open_answer(engine, session_id, "final", "comments", "ok", now=T0)
    state = study_sessions.load_session_state(engine, session_id)
    assert state.code == "R01" and state.condition_order == ("pecan", "segma") and not state.withdrawn
    assert state.events == {"consent_accepted"} and state.questionnaires == {"pecan"}
    assert state.open_answers == {("final", "comments")}
    block = state.block("pecan", "test")
    assert block is not None and block.started_at == at(1) and state.block("segma", "test") is None
    t = state.target(target_id)
    assert (t.style, t.tolerance, t.limit, t.status, t.real_attempts, t.previews) == ((30.0,), (3.0,), 3, "succeeded", 1, 0)
    got = t.attempts[0]
    from dataclasses import replace
    assert got == replace(written, id=got.id, target_id=target_id, number=1, acted_at=at(3), decision_time_ms=2000.0,
                          decision_time_source="server")
    with pytest.raises(LookupError, match="no longer exists"):
        study_sessions.load_session_state(engine, 999)


def test_session_progress_counts_real_attempts_and_finished_test_targets(engine, session_id: int, target_id: int) -> None:
    recording.record_attempt(engine, target_id, Attempt(kind="preview", is_real=False, latent=(0.0,)), now=T0)
    recording.record_attempt(engine, target_id, slider(0.1, success=True), now=T0)
    study_sessions.set_current_step(engine, session_id, "pecan/test/0")
    (p,) = study_sessions.session_progress(engine, "robot")
    assert (p.code, p.real_attempts, p.targets_done, p.current_step, p.simulated) == ("R01", 1, 1, "pecan/test/0", False)
    assert study_sessions.session_progress(engine, "driving") == []


def test_questionnaire_values_checked_before_writing(engine, session_id: int) -> None:
    scales = {"easy_1": "easy", "easy_2": "easy"}
    with pytest.raises(ValueError, match="'easy_2' is 8, outside the Likert range 1-7"):
        questionnaires.save_questionnaire(engine, session_id, "pecan", {"easy_1": 5, "easy_2": 8}, scales, now=T0)
    with pytest.raises(ValueError, match="integer 1-7"):
        questionnaires.save_questionnaire(engine, session_id, "pecan", {"easy_1": True}, scales, now=T0)
    assert _count(engine, QuestionnaireAnswer) == 0
    assert questionnaires.save_questionnaire(engine, session_id, "pecan", {"easy_1": 5, "easy_2": 2}, scales, now=T0) == 2
    questionnaires.save_questionnaire(engine, session_id, "pecan", {"easy_1": 6}, scales, now=at(1))  # resubmit
    with session_scope(engine, read_only=True) as s:
        values = {r.item_id: (r.value, r.answered_at) for r in s.scalars(select(QuestionnaireAnswer))}
    assert values == {"easy_1": (6, at(1)), "easy_2": (2, T0)}


def test_open_answers_events_status_and_step(engine, session_id: int) -> None:
    questionnaires.save_open_answer(engine, session_id, "final", "preferred", "pecan", now=T0)
    questionnaires.save_open_answer(engine, session_id, "final", "preferred", "segma", now=T0)
    event_id = event_log.log_event(engine, "page_shown", "consent", session_id, {"step": 1}, now=T0)
    assert isinstance(event_id, int)
    with pytest.raises(ValueError, match="unknown session id 77"):
        event_log.log_event(engine, "error", session_id=77, now=T0)
    study_sessions.set_session_status(engine, session_id, "in_progress", now=at(1))
    study_sessions.set_current_step(engine, session_id, "pecan/test/target-0")
    study_sessions.set_session_status(engine, session_id, "completed", now=at(2))
    with pytest.raises(ValueError, match="session status"):
        study_sessions.set_session_status(engine, session_id, "paused", now=T0)
    s = study_sessions.list_sessions(engine, "robot")[0]
    assert s.current_step == "pecan/test/target-0" and (s.started_at, s.ended_at) == (at(1), at(2))


def test_delete_participant_removes_everything(engine, target_id: int) -> None:
    out = Outcome(task="place_cup", style=(30.5,), error=0.5, within=True, task_error=0.2)
    recording.record_attempt(engine, target_id, slider(0.1, outcomes=(out,)), now=T0)
    enrollment.delete_participant(engine, "R01", now=T0)
    assert _count(engine, Participant) == 0 and _count(engine, AttemptRow) == 0
    with pytest.raises(ValueError, match="unknown participant code 'R01'"):
        enrollment.withdraw_participant(engine, "R01", now=T0)


def test_browser_times_give_the_decision_time_and_are_kept_beside_the_servers(engine, target_id: int) -> None:
    # the server saw the page 5 s before the action (network, rendering); the browser painted the
    # stimulus 1.25 s before the press: the decision time is the browser's, the server's times stay
    rec = recording.record_attempt(engine, target_id, slider(0.1, task="place_cup", shown_at=at(1),
                                                        browser_shown_ms=1.7e12, browser_acted_ms=1.7e12 + 1250.0),
                              now=at(6))
    a = rec.attempt
    assert (a.decision_time_ms, a.decision_time_source) == (1250.0, "browser")
    assert (a.shown_at, a.acted_at, a.browser_shown_ms, a.browser_acted_ms) == (at(1), at(6), 1.7e12, 1.7e12 + 1250.0)
    # only the server's times: the server's difference, so marked
    b = recording.record_attempt(engine, target_id, slider(0.2, task="place_cup", shown_at=at(6)), now=at(8)).attempt
    assert (b.decision_time_ms, b.decision_time_source, b.browser_shown_ms) == (2000.0, "server", None)
    with pytest.raises(ValueError, match="browser_acted_ms .* is before browser_shown_ms"):
        recording.record_attempt(engine, target_id, slider(0.3, task="place_cup", browser_shown_ms=2000.0,
                                                      browser_acted_ms=1000.0), now=at(9))


def test_refusals_are_typed_and_still_value_errors(engine, target_id: int) -> None:
    """Callers tell the rules apart by type (`db.errors`), never by the message."""
    from db import errors

    recording.finish_target(engine, target_id, "exhausted", now=at(2))
    with pytest.raises(errors.TargetFinished) as finished:
        recording.record_attempt(engine, target_id, slider(0.1), now=at(3))
    assert isinstance(finished.value, ValueError) and finished.value.status == "exhausted"
    block = recording.get_target(engine, target_id).block_id
    one = recording.add_target(engine, block, cup(limit=1, index=1), now=at(4))
    recording.record_attempt(engine, one, slider(0.2, action_key="k"), now=at(5))
    with pytest.raises(errors.ActionKeyReused):
        recording.record_attempt(engine, target_id, slider(0.2, action_key="k"), now=at(6))
    with pytest.raises(errors.UnknownSession):
        study_sessions.set_session_status(engine, 999, "completed", now=at(6))
    with pytest.raises(errors.UnknownParticipant):
        enrollment.withdraw_participant(engine, "NOBODY", now=at(6))
    with pytest.raises(errors.ParticipantExists):
        enrollment.register_participant(engine, "R01", "robot", now=at(6))
    with pytest.raises(errors.NotEnrolled):
        study_sessions.find_session(engine, "R01", "driving")
    with pytest.raises(errors.SessionGone):
        study_sessions.load_session_state(engine, 999)


def test_the_attempt_limit_is_its_own_error(engine, session_id: int) -> None:
    """A real attempt beyond the limit on a target still open (its end not recorded, e.g. a row
    written before the target-ending rule) is AttemptLimitReached, whatever its message says."""
    from db import errors

    block = recording.start_block(engine, session_id, "pecan", 0, "test", now=T0)
    tid = recording.add_target(engine, block, cup(limit=1), now=T0)
    recording.record_attempt(engine, tid, slider(0.1), now=at(1))
    with session_scope(engine) as s:  # the end was not recorded
        s.get(Target, tid).status = "open"
    with pytest.raises(errors.AttemptLimitReached) as limit:
        recording.record_attempt(engine, tid, slider(0.2), now=at(2))
    assert (limit.value.target_id, limit.value.limit) == (tid, 1) and isinstance(limit.value, ValueError)
    # a preview is not counted: it is recorded, and its write applies the ending rule the first missed
    preview = recording.record_attempt(engine, tid, Attempt(kind="preview", is_real=False, latent=(0.3,)), now=at(3))
    assert (preview.attempt.number, preview.real_attempts, preview.target_status) == (2, 1, "exhausted")


def test_only_plain_values_leave_the_storage_modules() -> None:
    """No public function of db's job modules is annotated to return an ORM row."""
    import inspect
    import typing

    from db import models, study_links

    orm = {c for c in vars(models).values() if isinstance(c, type) and issubclass(c, (models.Base, models.DeploymentBase))}
    offenders = []
    for module in (enrollment, study_sessions, recording, questionnaires, event_log, study_links):
        for name, fn in vars(module).items():
            if name.startswith("_") or not inspect.isfunction(fn) or fn.__module__ != module.__name__:
                continue
            returned = typing.get_type_hints(fn).get("return")
            seen = {returned, *typing.get_args(returned)} | {a for x in typing.get_args(returned) for a in typing.get_args(x)}
            if seen & orm:
                offenders.append(f"{module.__name__}.{name} -> {returned}")
    assert not offenders, offenders
    from db.values import SessionInfo

    assert SessionInfo.__dataclass_params__.frozen
