"""Crash points at every database write of a full driving session (issue 19's audit, kept).

A deterministic participant (tests/study/fakes.py models; the shipped driving protocol: consent,
instructions, a PECAN target, its questionnaire, an APReL target, its questionnaire, the final
page) is driven once without failures: that reference run counts the session's write
transactions. Then, for every write transaction k and each of three positions, a fresh session
is driven and the "process dies" there:

- `before`: when transaction k begins (nothing of it executed);
- `inside`: at its COMMIT (every statement executed, nothing committed);
- `after`: right after its COMMIT returned (committed, but the action never acknowledged).

From the crash on, every database access of the dead engine fails (like a killed process); the
session is then reopened from its token by a new engine (the restarted app), and the participant
carries on (repeating the interrupted action, with the same action key where the page would
reuse it). Checked:

- the resumed step is the step the participant was on, or (only when the interrupted action's
  write committed) the step after it; never a skipped or an earlier one;
- every attempt acknowledged before the crash is in the database, once; no attempt doubled;
  attempts numbered 1..n per target; no target closed without its successful attempt;
- at the end the session's data equals the reference run's (attempts, answers, status).

The fast default runs a subset of crash points (4 transactions spread over the session, each
position); the full sweep (22 transactions x 3 positions, about 2 minutes) is marked slow.
"""

from __future__ import annotations

import contextlib
import itertools
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
import pytest
from sqlalchemy import event, select

from db import models as m
from db import enrollment, session
from db.models import utcnow
from db.session import _READ_ONLY, init_db, session_scope
from db.values import CONSENT_EVENT, INSTRUCTIONS_EVENT
from study.engine import EngineError, SessionEngine
from study.protocols import load_protocol
from study_fakes import fake_driving_resources

POSITIONS = ("before", "inside", "after")
RESOURCES = fake_driving_resources(grid=(6, 5))  # shared: read-only models and pools


class Killed(RuntimeError):
    """The process died here."""


class CrashSwitch:
    """Counts the engine's write transactions; kills the "process" at (k, position)."""

    def __init__(self, engine, k: Optional[int] = None, position: str = "before") -> None:
        self.engine, self.k, self.position = engine, k, position
        self.writes = 0
        self.dead = False
        self.fired = False
        self._current: Optional[int] = None  # the write transaction in progress (its number)

    def _die(self) -> None:
        self.dead = self.fired = True
        raise Killed(f"killed {self.position} write transaction {self.k}")

    def on_begin(self, conn) -> None:
        if self.dead:
            raise Killed("the process is dead")
        if conn.get_execution_options().get(_READ_ONLY, False):
            self._current = None
            return
        self.writes += 1
        self._current = self.writes
        if self.writes == self.k and self.position == "before":
            self._die()

    def on_commit(self, conn) -> None:
        if self.dead:
            raise Killed("the process is dead")
        if self._current == self.k and not self.fired:
            if self.position == "inside":
                self._die()
            self.committing = self.k

    def run_write(self, engine, fn, *args, **kwargs):
        """`db.session.run_write`, dying right after write transaction k committed ("after")."""
        self.committing = None
        result = self._real_run_write(engine, fn, *args, **kwargs)
        if self.position == "after" and self.committing == self.k and not self.fired:
            self._die()
        return result

    @contextlib.contextmanager
    def armed(self):
        self.committing = None
        self._real_run_write = session.run_write
        event.listen(self.engine, "begin", self.on_begin)
        event.listen(self.engine, "commit", self.on_commit)
        # every write of db goes through run_write: replaced in each db module that holds it
        holders = [mod for name, mod in sorted(sys.modules.items())
                   if name.startswith("db.") and getattr(mod, "run_write", None) is self._real_run_write]
        assert {"db.enrollment", "db.recording", "db.study_sessions"} <= {mod.__name__ for mod in holders}
        for mod in holders:
            mod.run_write = self.run_write
        try:
            yield self
        finally:
            for mod in holders:
                mod.run_write = self._real_run_write
            event.remove(self.engine, "begin", self.on_begin)
            event.remove(self.engine, "commit", self.on_commit)


@dataclass
class Run:
    """What one driven session saw: the steps in order, the acknowledged action keys."""

    steps: list[str] = field(default_factory=list)
    acknowledged: list[str] = field(default_factory=list)
    crashed_on: Optional[str] = None  # the step shown when the process died
    resumed_at: Optional[str] = None
    interrupted_key: Optional[str] = None  # the key of the target action being made, if any
    in_action: bool = False  # the crash hit an action (else the step computation before one)
    reference: tuple[str, ...] = ()  # the steps of the crash-free run


def _hit(style) -> tuple[float, float]:
    return ((style[0] - 71.5) / 30.0, (style[1] - 20.0) / 10.0)


def _miss(style) -> tuple[float, float]:
    z = _hit(style)
    return (-0.95 if z[0] > 0 else 0.95, -0.95 if z[1] > 0 else 0.95)


def _act(eng: SessionEngine, step, run: Run) -> None:
    """One participant action on `step`, a function of the recorded state only (so every run
    makes the same actions); the key the page would send."""
    run.interrupted_key = None
    if step.kind == "consent":
        eng.accept_consent()
    elif step.kind == "instructions":
        eng.finish_instructions()
    elif step.kind == "target":
        t = step.target
        key = f"{step.id}:n{len(t.history)}"
        run.interrupted_key = key
        if t.interface == "square":
            eng.click(_miss(t.style) if not t.history else _hit(t.style), action_key=key, target_id=t.target_id)
        else:
            q = eng.next_query()
            target = np.asarray(t.style)
            da = np.linalg.norm((np.asarray(q.style_a) - target) / (60.0, 20.0))
            db = np.linalg.norm((np.asarray(q.style_b) - target) / (60.0, 20.0))
            eng.answer_query(0 if da <= db else 1, action_key=key, target_id=t.target_id)
        run.acknowledged.append(key)
    elif step.kind == "questionnaire":
        eng.submit_questionnaire(step.method, {item: 3 + i % 3 for i, (item, _, _) in enumerate(step.items)},
                                 {q: f"about {step.method}" for q, _ in step.open_questions})
    elif step.kind == "final":
        eng.submit_final(step.choices[0], "thanks")
    else:  # pragma: no cover
        raise AssertionError(f"unexpected step {step.id}")


def _drive(engine, token: str, switch: Optional[CrashSwitch] = None, max_actions: int = 200,
           reference: tuple[str, ...] = ()) -> Run:
    """Drive the session to its end; with `switch`, survive one crash by restarting the engine."""
    run = Run(reference=reference)
    eng = SessionEngine.open(engine, token, resources=RESOURCES)
    for _ in range(max_actions):
        try:
            step = eng.step()
            if not run.steps or run.steps[-1] != step.id:
                run.steps.append(step.id)
            if step.kind == "done":
                return run
            run.in_action = True
            _act(eng, step, run)
            run.in_action = False
        except (Killed, EngineError) as exc:
            if switch is None or not switch.dead:
                raise
            assert isinstance(exc, Killed) or isinstance(exc.__cause__, Killed), exc
            run.crashed_on = run.steps[-1] if run.steps else None
            switch.dead = False  # the app restarts: a new engine on the same database
            eng = SessionEngine.open(engine, token, resources=RESOURCES)
            run.resumed_at = eng.step().id
            _check_integrity(engine, run)
    raise AssertionError(f"the session did not end: {run.steps[-5:]}")


def _attempts(engine) -> list[tuple]:
    with session_scope(engine, read_only=True) as s:
        rows = s.execute(
            select(m.Block.method, m.Block.kind, m.Target.index, m.Attempt.number, m.Attempt.action_key,
                   m.Attempt.kind, m.Attempt.latent_1, m.Attempt.latent_2, m.Attempt.choice, m.Attempt.success)
            .join(m.Target, m.Target.block_id == m.Block.id).join(m.Attempt, m.Attempt.target_id == m.Target.id)
            .order_by(m.Block.id, m.Target.index, m.Attempt.number)).all()
    return [tuple(r) for r in rows]


def _check_integrity(engine, run: Run) -> None:
    """No acknowledged attempt lost, none doubled, numbering contiguous, no target closed without
    its successful attempt; the resumed step is the interrupted one or the next."""
    rows = _attempts(engine)
    keys = [r[4] for r in rows]
    assert len(keys) == len(set(keys)), "an attempt was doubled"
    missing = set(run.acknowledged) - set(keys)
    assert not missing, f"acknowledged attempts lost: {missing}"
    for (method, kind, index), group in itertools.groupby(rows, key=lambda r: r[:3]):
        numbers = [r[3] for r in group]
        assert numbers == list(range(1, len(numbers) + 1)), (method, kind, index, numbers)
    with session_scope(engine, read_only=True) as s:
        for target in s.scalars(select(m.Target)):
            successes = [a.success for a in target.attempts if a.is_real]
            if target.status == "succeeded":
                assert successes and successes[-1] is True and successes.count(True) == 1, target.id
            elif target.status == "exhausted":
                assert len(successes) == target.attempt_limit and True not in successes, target.id
    # resumed where the participant was, or one step on; the same step when the interrupted
    # target action's attempt did not commit
    if run.crashed_on is not None:
        ref = list(run.reference)
        after = ref[ref.index(run.crashed_on) + 1] if run.crashed_on in ref[:-1] else None
        assert run.resumed_at in (run.crashed_on, after), (run.crashed_on, run.resumed_at, after)
        if run.in_action and run.interrupted_key is not None and run.interrupted_key not in keys:
            assert run.resumed_at == run.crashed_on, (run.crashed_on, run.resumed_at)


def _final_state(engine) -> tuple:
    with session_scope(engine, read_only=True) as s:
        sess = s.scalars(select(m.Session)).one()
        likert = sorted(s.execute(select(m.QuestionnaireAnswer.method, m.QuestionnaireAnswer.item_id,
                                         m.QuestionnaireAnswer.value)).all())
        opens = sorted(s.execute(select(m.OpenAnswer.method, m.OpenAnswer.question_id, m.OpenAnswer.text)).all())
        kinds = sorted(s.scalars(select(m.Event.kind).where(m.Event.kind.in_((CONSENT_EVENT, INSTRUCTIONS_EVENT)))))
    stamped = (sess.started_at is not None, sess.ended_at is not None)
    return sess.status, stamped, _attempts(engine), likert, opens, kinds


def _fresh(tmp_path: Path, name: str):
    engine = init_db(f"sqlite:///{tmp_path / f'{name}.sqlite'}")
    p = load_protocol("driving")
    enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    reg = enrollment.register_participant(engine, "K01", "driving", now=utcnow())
    return engine, reg.token


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[int, Run, tuple]:
    tmp = tmp_path_factory.mktemp("reference")
    engine, token = _fresh(tmp, "reference")
    switch = CrashSwitch(engine)  # counts only
    with switch.armed():
        run = _drive(engine, token)
    state = _final_state(engine)
    engine.dispose()
    assert state[:2] == ("completed", (True, True)) and len(state[2]) >= 3 and len(state[5]) == 2
    return switch.writes, run, state


def _crash_and_check(tmp_path: Path, reference, k: int, position: str) -> None:
    writes, ref_run, ref_state = reference
    engine, token = _fresh(tmp_path, f"crash-{k}-{position}")
    switch = CrashSwitch(engine, k, position)  # counts from the session's first action on
    with switch.armed():
        run = _drive(engine, token, switch, reference=tuple(ref_run.steps))
    assert switch.fired, f"write transaction {k} never ran"
    _check_integrity(engine, run)
    assert _final_state(engine) == ref_state
    # no step skipped: the crash run visits the reference's steps in order
    assert [s for s in run.steps if s in ref_run.steps] == ref_run.steps
    engine.dispose()


def test_the_reference_session_makes_many_writes(reference) -> None:
    writes, run, state = reference
    assert writes >= 15, writes  # every write below is a crash point
    print(f"the reference session makes {writes} write transactions")
    assert run.steps[0] == "consent" and run.steps[-1] == "done"


@pytest.mark.parametrize("position", POSITIONS)
@pytest.mark.parametrize("k", [1, 8, 15, 22])
def test_crash_points_fast_subset(tmp_path: Path, reference, k: int, position: str) -> None:
    if k > reference[0]:
        pytest.skip(f"the session makes only {reference[0]} writes")
    _crash_and_check(tmp_path, reference, k, position)


@pytest.mark.slow
def test_crash_at_every_write_of_the_session(tmp_path: Path, reference) -> None:
    """Every write transaction x before/inside/after its commit (the audit's sweep)."""
    writes = reference[0]
    for k in range(1, writes + 1):
        for position in POSITIONS:
            where = tmp_path / f"{k}-{position}"
            where.mkdir()
            _crash_and_check(where, reference, k, position)
