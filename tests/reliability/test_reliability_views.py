"""D1 and D2: several views (browser tabs, the console's tab) acting on one session at once.

Every action carries the target it was made on; an action on a target that is no longer current is
refused ("this session continues in another window") and recorded nowhere; a repeated action key
returns the recorded result. Checked in the database after 2-4 threads race on one session."""

from __future__ import annotations

import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import select

from db import models as m
from db import enrollment, questionnaires, recording
from db.models import utcnow
from db.session import init_db, session_scope
from study.engine import EngineError, SessionEngine
from study.protocols import load_protocol
from study_fakes import fake_driving_resources, fake_robot_resources
from study.protocols.schema import TargetSpec



@pytest.fixture()
def db(tmp_path: Path):
    engine = init_db(f"sqlite:///{tmp_path / 'views.sqlite'}")
    p = load_protocol("driving")
    enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    yield engine
    engine.dispose()


def _hit(style) -> tuple[float, float]:
    """A click inside both tasks' tolerance of the fake driving model (tests/study/fakes.py)."""
    return ((style[0] - 70.0 - 1.5) / 30.0, (style[1] - 20.0) / 10.0)


# the driving protocol with 8 targets per method and 4 attempts each: many target changes to race on
PROTOCOL = replace(load_protocol("driving"), targets=(TargetSpec(None, 8, False),), attempt_limit=4)


def _open(db, sid: int, res) -> SessionEngine:
    return SessionEngine(db, sid, PROTOCOL, resources=res)


def _start(db) -> tuple[int, object]:
    reg = enrollment.register_participant(db, "P01", "driving", now=utcnow())
    res = fake_driving_resources(grid=(6, 5))
    eng = _open(db, reg.session_id, res)
    eng.accept_consent()
    eng.finish_instructions()
    return reg.session_id, res


def _view(db, token, res, seed: int, log: list, errors: list, shared_keys: bool, max_actions: int = 25) -> None:
    """One open page: read the step, think a little (the page may go stale meanwhile), act on it."""
    rng = np.random.default_rng(seed)
    eng = _open(db, token, res)
    try:
        for i in range(max_actions):
            step = eng.step()
            if step.kind != "target" or step.target.interface != "square":
                return
            t = step.target
            time.sleep(float(rng.uniform(0, 0.01)))
            z = _hit(t.style) if rng.random() < 0.25 else (float(rng.uniform(-1, -0.6)), 1.0)
            # shared keys: two views of the same page send the same key (the app's click_key)
            key = f"t{t.target_id}:n{len(t.history)}" if shared_keys else f"v{seed}:{i}"
            try:
                r = eng.click(z, action_key=key, target_id=t.target_id)
            except EngineError as exc:
                log.append(("refused", key, t.target_id, exc.kind, str(exc)))
                continue
            log.append(("ok", key, t.target_id, r.duplicate, r.attempt.id, bool(r.success)))
    except Exception as exc:  # any other error fails the test
        errors.append(repr(exc))


def _check(db, log: list) -> None:
    with session_scope(db, read_only=True) as s:
        targets = s.scalars(select(m.Target).join(m.Block).order_by(m.Target.id)).all()
        by_key = {a.action_key: a for t in targets for a in t.attempts}
        for t in targets:
            attempts = sorted(t.attempts, key=lambda a: a.number)
            successes = [a for a in attempts if a.success]
            if t.status == "succeeded":
                assert successes and attempts[-1].success, f"target {t.id} closed without its success as last attempt"
            else:
                assert not successes, f"target {t.id} has a success but is {t.status}"
            if t.status == "exhausted":
                assert sum(a.is_real for a in attempts) == t.attempt_limit
            assert len(successes) <= 1, f"target {t.id} has attempts after its success"
    for entry in log:
        if entry[0] == "ok":
            _, key, target_id, _dup, attempt_id, success = entry
            row = by_key[key]
            assert row.target_id == target_id, f"attempt {key} made on target {target_id} landed on {row.target_id}"
            assert row.id == attempt_id and bool(row.success) == success, "a duplicate key returned another result"
        else:
            _, key, target_id, reason, message = entry
            assert reason == "stale_step" and "another window" in message, entry
            row = by_key.get(key)
            assert row is None or row.target_id == target_id  # a shared key may be another view's


@pytest.mark.parametrize("n_views,shared_keys", [(2, True), (3, False), (4, True), (4, False)])
def test_concurrent_views_never_record_on_a_step_they_were_not_made_on(db, n_views, shared_keys) -> None:
    token, res = _start(db)
    log: list = []
    errors: list = []
    threads = [threading.Thread(target=_view, args=(db, token, res, k, log, errors, shared_keys)) for k in range(n_views)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(60)
    assert not errors, errors
    assert any(e[0] == "ok" for e in log)
    _check(db, log)


def test_a_stale_page_is_refused_and_recorded_nowhere(db) -> None:
    token, res = _start(db)
    a, b = _open(db, token, res), _open(db, token, res)
    old = a.step().target  # both tabs show the first target
    assert b.click(_hit(old.style), action_key="b1", target_id=old.target_id).target_status == "succeeded"
    new = b.step().target
    assert new.target_id != old.target_id
    with pytest.raises(EngineError, match="continues there") as info:
        a.click(_hit(old.style), action_key="a1", target_id=old.target_id)
    assert info.value.kind == "stale_step"
    assert recording.find_attempt(db, "a1") is None and b.step().target.history == ()
    # the same key again (a repeated event of b's page) returns the recorded result, not a new one
    again = a.click(_hit(old.style), action_key="b1", target_id=old.target_id)
    assert again.duplicate and again.success and again.attempt.target_id == old.target_id
    # the same key at another point is another view's click: refused as stale, nothing recorded
    with pytest.raises(EngineError, match="continues there"):
        a.click((-1.0, 1.0), action_key="b1", target_id=old.target_id)


def test_a_write_that_loses_the_race_is_refused_as_stale(db, monkeypatch) -> None:
    """Both views pass the step check; the other one closes the target before this one's write."""
    token, res = _start(db)
    a, b = _open(db, token, res), _open(db, token, res)
    t = a.step().target
    real = recording.record_attempt

    def record_after_b(engine, target_id, attempt, *, now):
        monkeypatch.setattr(recording, "record_attempt", real)
        b.click(_hit(t.style), action_key="b-wins", target_id=t.target_id)
        return real(engine, target_id, attempt, now=now)

    monkeypatch.setattr(recording, "record_attempt", record_after_b)
    with pytest.raises(EngineError, match="another window") as info:
        a.click((-1.0, 1.0), action_key="a-late", target_id=t.target_id)
    assert info.value.kind == "stale_step" and recording.find_attempt(db, "a-late") is None


# --------------------------------------------------------------------------- D2: questionnaires


def _to_questionnaire(db) -> tuple[int, object]:
    """A driving session (one target per method) played up to its first questionnaire."""
    reg = enrollment.register_participant(db, "Q01", "driving", now=utcnow())
    res = fake_driving_resources(grid=(6, 5))
    eng = SessionEngine.open(db, reg.token, resources=res)
    eng.accept_consent()
    eng.finish_instructions()
    t = eng.step().target
    eng.click(_hit(t.style), action_key="q-hit", target_id=t.target_id)
    assert eng.step().kind == "questionnaire"
    return reg.session_id, res


def _stored(db, sid: int, method: str):
    return questionnaires.questionnaire_answers(db, sid, method)


def test_a_second_views_questionnaire_is_refused_not_merged(db, monkeypatch) -> None:
    """View B passes the step check, then view A submits before B writes: B's answers are refused
    (before the fix: Likert answers from B, free text from A)."""
    import surveys

    sid, res = _to_questionnaire(db)
    proto = load_protocol("driving")
    a, b = SessionEngine(db, sid, proto, resources=res), SessionEngine(db, sid, proto, resources=res)
    step = a.step()
    first = ({item: 2 for item, _, _ in step.items}, {q: "from A" for q, _ in step.open_questions})
    second = ({item: 6 for item, _, _ in step.items}, {q: "from B" for q, _ in step.open_questions})
    real = surveys.validate_answers
    calls = []

    def a_submits_meanwhile(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:  # B's validation: A's whole submission lands now
            a.submit_questionnaire(step.method, *first)
        return real(*args, **kwargs)

    monkeypatch.setattr(surveys, "validate_answers", a_submits_meanwhile)
    with pytest.raises(EngineError, match="already submitted .*another window") as info:
        b.submit_questionnaire(step.method, *second)
    assert info.value.kind == "already_submitted"
    assert _stored(db, sid, step.method) == first
    monkeypatch.setattr(surveys, "validate_answers", real)
    assert a.submit_questionnaire(step.method, *first).kind != "questionnaire"  # a double submit: ignored
    with pytest.raises(EngineError, match="already submitted"):  # B again, now after the fact
        b.submit_questionnaire(step.method, *second)
    assert _stored(db, sid, step.method) == first


@pytest.mark.parametrize("n_views", [2, 4])
def test_racing_questionnaire_submissions_keep_exactly_one(db, n_views) -> None:
    sid, res = _to_questionnaire(db)
    proto = load_protocol("driving")
    views = [SessionEngine(db, sid, proto, resources=res) for _ in range(n_views)]
    step = views[0].step()
    for v in views:
        v.step()
    outcomes: dict[int, str] = {}
    gate = threading.Barrier(n_views)

    def submit(k: int) -> None:
        gate.wait()
        try:
            views[k].submit_questionnaire(step.method, {item: k + 1 for item, _, _ in step.items},
                                          {q: f"view {k}" for q, _ in step.open_questions})
            outcomes[k] = "saved"
        except EngineError as exc:
            outcomes[k] = exc.kind
        except Exception as exc:  # noqa: BLE001 - reported by the assertion below
            outcomes[k] = repr(exc)

    threads = [threading.Thread(target=submit, args=(k,)) for k in range(n_views)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(60)
    winners = [k for k, o in outcomes.items() if o == "saved"]
    assert len(winners) == 1 and all(o == "already_submitted" for k, o in outcomes.items() if k not in winners), outcomes
    k = winners[0]
    likert, opens = _stored(db, sid, step.method)
    assert set(likert.values()) == {k + 1} and set(opens.values()) == {f"view {k}"}


def test_stale_slider_and_query_actions_are_refused(db) -> None:
    """The slider (robot) and the APReL answer carry their target too."""
    p = load_protocol("robot")
    enrollment.ensure_study(db, p.id, p.title, p.conditions, now=utcnow())
    reg = enrollment.register_participant(db, "S01", "robot", now=utcnow())
    res = fake_robot_resources()
    a, b = (SessionEngine.open(db, reg.token, resources=res) for _ in range(2))
    a.accept_consent()
    a.finish_instructions()
    step = a.step()
    t = step.target
    v = (t.style[0] - 20.5 - (2.0 if step.method == "segma" else 0.0)) / 15.0
    assert b.slider(v, t.task, False, action_key="b-ex", target_id=t.target_id).target_status == "succeeded"
    with pytest.raises(EngineError, match="another window") as info:
        a.slider(v, t.task, True, action_key="a-pv", target_id=t.target_id)
    assert info.value.kind == "stale_step" and recording.find_attempt(db, "a-pv") is None

    sid, dres = _to_questionnaire(db)
    eng = SessionEngine(db, sid, load_protocol("driving"), resources=dres)
    first = eng.step()
    eng.submit_questionnaire(first.method, {i: 4 for i, _, _ in first.items})
    done_target = [tg.id for blk in eng.state.blocks for tg in blk.targets][0]
    current = eng.step()
    assert current.target.interface == "queries" and current.target.target_id != done_target
    with pytest.raises(EngineError, match="another window"):
        eng.answer_query(0, action_key="q-stale", target_id=done_target)
    assert recording.find_attempt(db, "q-stale") is None
    assert eng.answer_query(0, action_key="q-ok", target_id=current.target.target_id).attempt.target_id == current.target.target_id
