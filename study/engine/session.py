"""`SessionEngine`: one participant's session, driven by the app or a simulated participant.

State lives in the database only (see docs/engine.md). `step()` reads the session's
`db.values.SessionState`, asks the planner (`study.engine.planner.plan`) where the participant is,
applies the writes the planner asks for first (start a block, create targets, close a finished
block or target) and returns the `Step`. The actions check the step, compute what the action
achieved with the injected resources, and record it with `db.recording.record_attempt`, which
applies the duplicate rule (`study.engine.duplicates`) and the target-ending rule in the same
transaction.

Time: every action reads the injected `clock` once; that `now` stamps every row the action writes
and is the end of the server's decision time (`now - shown_at`). A fake clock therefore gives exact
timestamps and decision times end to end. The app also passes the browser's own times
(`browser_times`: stimulus painted, press); when given they are the decision time's source, the
server's times are kept beside them.

Cost (issue 18): an action reads the `SessionState` once, and the duplicate rule is answered from
that read (an action key recorded in this session is in it; `record_attempt` still applies the
rule in its own transaction, for keys recorded elsewhere or in between), so a click is one read
and one committed write, plus a planner write only when the protocol needs one.
"""

from __future__ import annotations

import datetime as dt
import functools
import logging
import math
import uuid
from dataclasses import replace
from typing import Any, Callable, Optional, Sequence, Union

import numpy as np

import surveys
from db import event_log, questionnaires, recording, study_sessions
from db.enrollment import record_decline
from db.errors import AttemptLimitReached, TargetFinished
from db.clock import utcnow  # the default clock
from db.session import as_engine
from db.values import INSTRUCTIONS_EVENT, Attempt, Outcome, SessionState
from study.domain import StudyDomain
from study.engine import duplicates, planner
from study.engine.aprel import AprelState
from study.engine.errors import EngineError, from_exception, strip_nul
from study.engine.resources import DrivingResources, Resources, ResourcesFor, RobotResources
from study.engine.scoring import score_style, summary_error, summary_task_error
from study.engine.steps import AttemptResult, Query, Step
from study.engine.targets import sample_style
from study.protocols import Protocol, load_protocol

CORNERS = ((-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0))
Clock = Callable[[], dt.datetime]
# (stimulus on screen, press) on the browser's performance clock, Unix epoch ms; None: not sent
BrowserTimes = Optional[tuple[Optional[float], Optional[float]]]


def _browser(times: BrowserTimes) -> dict[str, Optional[float]]:
    """The attempt fields of `browser_times` (both None when the page sent none)."""
    shown, acted = times if times is not None else (None, None)
    return {"browser_shown_ms": shown, "browser_acted_ms": acted}


LOG = logging.getLogger("study.engine")


def _log_failure(engine: Any, error: EngineError, session_id: Optional[int], now: dt.datetime, **payload: Any) -> None:
    """Write `error`'s detail to the events log; when the database cannot take it (disk full,
    unreachable) to the Python log (`study.engine`, stderr of the app) instead."""
    try:
        event_log.log_event(engine, "error", error.detail, session_id=session_id,
                            payload={"reason": error.kind, **payload}, now=now)
    except Exception as exc:  # the failure itself may be that the database cannot be written
        LOG.error("session %s: %s (%s); the event could not be written: %s", session_id, error.kind,
                  error.detail, exc)


def participant_action(method: Callable) -> Callable:
    """Every failure of `method` leaves as an EngineError (`study.engine.errors.from_exception`),
    its detail in the events log: a page shows the participant a message, never a traceback."""

    @functools.wraps(method)
    def guarded(self: "SessionEngine", *args: Any, **kwargs: Any) -> Any:
        try:
            return method(self, *args, **kwargs)
        except EngineError:
            raise  # already logged where it was raised
        except Exception as exc:
            error = from_exception(exc)
            _log_failure(self.engine, error, self.session_id, self.clock(), action=method.__name__,
                         step=self._state.current_step)
            raise error from exc

    return guarded


class SessionEngine:
    """Headless, database-backed session of one participant (see docs/engine.md).

    `resources`: the models and measures (`DrivingResources` / `RobotResources`), or a loader
    `(protocol, participant code) -> resources` called on first use; the engine never loads models
    itself. `clock`: returns an aware UTC datetime; it stamps every write.
    """

    def __init__(
        self,
        engine: Any,
        session_id: int,
        protocol: Protocol,
        *,
        resources: Union[Resources, ResourcesFor, None] = None,
        clock: Clock = utcnow,
        instrument: Any = None,
        state: Optional[SessionState] = None,
    ) -> None:
        self.engine = engine
        self.session_id = session_id
        self.protocol = protocol
        self.domain: StudyDomain = protocol.study_domain
        self.clock = clock
        self._loader: Optional[ResourcesFor] = None
        self._resources: Optional[Resources] = None
        if isinstance(resources, (DrivingResources, RobotResources)):
            self._resources = resources
        elif resources is not None:
            self._loader = resources
        self._instrument = instrument
        self._aprel: Optional[AprelState] = None
        self._corners: dict[str, dict] = {}
        # `state`: the session's state just read by the caller (`open`), saving a second read
        self._state = state if state is not None and state.id == session_id else study_sessions.load_session_state(engine, session_id)

    # ---------------------------------------------------------------- opening
    @classmethod
    def open(
        cls,
        db: Any,
        token: str,
        *,
        resources: Union[Resources, ResourcesFor, None] = None,
        clock: Clock = utcnow,
        instrument: Any = None,
    ) -> "SessionEngine":
        """The session of participant `token` in `db` (a database URL or a SQLAlchemy Engine);
        EngineError (and an event) if the token is unusable."""
        engine = as_engine(db)
        try:
            sid = study_sessions.session_id_for_token(engine, token)
        except Exception as exc:  # e.g. the database is unreachable or the token key unreadable
            error = from_exception(exc)
            _log_failure(engine, error, None, clock(), action="open")
            raise error from exc
        if sid is None:
            # no part of the token: a mistyped link shares most of its characters with a valid one
            length = len(token) if isinstance(token, str) else None
            msg = "This participant link is not valid (unknown or expired token). Please ask the experimenter for a new link."
            event_log.log_event(engine, "error", msg, payload={"reason": "bad_token", "token_length": length}, now=clock())
            raise EngineError(msg, "bad_token")
        return cls.for_session(engine, sid, resources=resources, clock=clock, instrument=instrument)

    @classmethod
    def for_session(
        cls,
        db: Any,
        session_id: int,
        *,
        resources: Union[Resources, ResourcesFor, None] = None,
        clock: Clock = utcnow,
        instrument: Any = None,
    ) -> "SessionEngine":
        """The session `session_id` (the experimenter console's way in: it holds no clear link
        token, `db.tokens`); EngineError (and an event) if its protocol cannot be used."""
        engine = as_engine(db)
        sid = session_id
        try:
            state = study_sessions.load_session_state(engine, sid)
            try:
                protocol = load_protocol(state.study_id)
            except ValueError as exc:
                msg = f"The protocol of this session cannot be used: {exc}"
                raise EngineError(msg, "protocol") from exc
            return cls(engine, sid, protocol, resources=resources, clock=clock, instrument=instrument,
                       state=state)
        except Exception as exc:
            error = from_exception(exc)
            _log_failure(engine, error, None if error.kind == "session_gone" else sid, clock(), action="open")
            raise error from exc

    # ---------------------------------------------------------------- helpers
    def _fail(self, reason: str, message: str, **payload: Any) -> EngineError:
        """Log an error event for this session and return the EngineError to raise."""
        error = EngineError(message, reason)
        _log_failure(self.engine, error, self.session_id, self.clock(), step=self._state.current_step, **payload)
        return error

    @participant_action
    def log(self, kind: str, message: Optional[str] = None, **payload: Any) -> None:
        """Write an event of this session (e.g. page_shown) at the clock's now."""
        event_log.log_event(self.engine, kind, message, session_id=self.session_id, payload=payload or None,
                            now=self.clock())

    @property
    def state(self) -> SessionState:
        """The last state read from the database."""
        return self._state

    @property
    def participant_code(self) -> str:
        return self._state.code

    @property
    def resources(self) -> Resources:
        """Models and measures: injected, or loaded on first use by the injected loader
        (EngineError + event if there is none or it fails)."""
        if self._resources is None:
            if self._loader is None:
                raise self._fail("models", "No models were given to this session (the app or the pilot injects them).")
            try:
                self._resources = self._loader(self.protocol, self._state.code)
            except Exception as exc:  # a corrupt or missing model file must not crash the page
                raise self._fail("models", f"The models for this session could not be loaded: {exc}") from exc
        return self._resources

    @property
    def instrument(self) -> Any:
        if self._instrument is None:
            self._instrument = surveys.load_instrument()
        return self._instrument

    def _reload(self) -> SessionState:
        self._state = study_sessions.load_session_state(self.engine, self.session_id)
        return self._state

    def label(self, method: str) -> str:
        """What the participant sees instead of the method id: "Interface 1", "Interface 2", …"""
        return planner.label(self._state, method)

    # ---------------------------------------------------------------- where are we
    def _sample(self, rng: np.random.Generator, task: Optional[str]) -> tuple[float, ...]:
        """A target style for `task` (planner callback): uniform in the resources' style ranges,
        away from the training demos (`study.engine.targets.sample_style`)."""
        res = self.resources
        sp = self.protocol.sampling
        if isinstance(res, RobotResources) and task is None:
            raise self._fail("protocol", "robot targets must name a task in the protocol")
        return sample_style(rng, res.style_ranges(task), sp.margin, res.demos_for(task), sp.min_distance_from_demos)

    def _apply(self, write: planner.Write, now: dt.datetime) -> None:
        if isinstance(write, planner.StartBlock):
            recording.start_block(self.engine, self.session_id, write.method, write.position, write.kind, now=now)
        elif isinstance(write, planner.AddTargets):
            recording.add_targets(self.engine, write.block_id, write.targets, now=now)
        elif isinstance(write, planner.FinishBlock):
            recording.finish_block(self.engine, write.block_id, now=now)
        elif isinstance(write, planner.SettleTarget):
            recording.settle_target(self.engine, write.target_id, now=now)
        else:  # pragma: no cover - the planner returns nothing else
            raise TypeError(f"unknown write {write!r}")

    def _step(self, now: dt.datetime, state: Optional[SessionState] = None) -> Step:
        """Plan the step at `now` from `state` (default: read now), applying the writes it needs."""
        state = self._reload() if state is None else state
        while True:
            try:
                out = planner.plan(state, self.protocol, now, sample=self._sample, instrument=self.instrument)
            except planner.ProtocolMismatch as exc:
                raise self._fail("protocol", str(exc)) from exc
            if isinstance(out, Step):
                break
            self._apply(out, now)
            state = self._reload()
        # withdrawn/declined: nothing is written any more (the console keeps showing where they were)
        if state.current_step != out.id and out.kind not in ("withdrawn", "declined"):
            study_sessions.set_current_step(self.engine, self.session_id, out.id)
            self._state = replace(state, current_step=out.id)
        return out

    @participant_action
    def step(self) -> Step:
        """Where the participant is, computed from the database (creating blocks/targets on entry)."""
        return self._step(self.clock())

    def _require_target(self, interface: str, now: dt.datetime, target_id: Optional[int] = None,
                        state: Optional[SessionState] = None) -> Step:
        """The current step, which must be a target of `interface`; with `target_id` (the target the
        page showed when the participant acted) it must also be that target, else the action is
        stale (another window moved the session on) and is refused, nothing recorded. `state`: the
        action's read of the session (default: read now)."""
        step = self._step(now, state)
        if target_id is not None and (step.kind != "target" or step.target is None or step.target.target_id != target_id):
            raise self._stale(target_id, step)
        if step.kind != "target" or step.target is None or step.target.interface != interface:
            raise self._fail("wrong_step", f"This action is not available now (the current step is {step.id!r}).", interface=interface)
        return step

    STALE_MESSAGE = ("This page is out of date: the session has moved on, perhaps in another window "
                     "(this session continues there). Nothing was recorded; the page now shows the current step.")

    def _stale(self, target_id: Optional[int], step: Optional[Step] = None) -> EngineError:
        """The refusal of an action made on a step that is no longer current (logged, not recorded)."""
        current = step.id if step is not None else self._state.current_step
        return self._fail("stale_step", self.STALE_MESSAGE, acted_on_target=target_id, current=current)

    # ---------------------------------------------------------------- fixed pages
    @participant_action
    def accept_consent(self) -> Step:
        """The participant agreed to take part; starts the session."""
        now = self.clock()
        step = self._step(now)
        if step.kind == "consent":
            study_sessions.record_consent(self.engine, self.session_id, now=now)  # event + status: one transaction
        elif step.kind == "withdrawn":
            raise self._fail("withdrawn", "This session has ended; nothing was recorded.")
        return self._step(now)

    @participant_action
    def decline_consent(self) -> Step:
        """The participant did not consent: status "declined" and a `consent_declined` event in one
        transaction (`db.enrollment.record_decline`); nothing else is recorded afterwards. Once the
        participant has consented (e.g. in another window) a decline changes nothing."""
        now = self.clock()
        step = self._step(now)
        if step.kind == "consent":
            record_decline(self.engine, self.session_id, now=now)
        elif step.kind == "withdrawn":
            raise self._fail("withdrawn", "This session has ended; nothing was recorded.")
        return self._step(now)

    @participant_action
    def finish_instructions(self) -> Step:
        """The participant read the instructions."""
        now = self.clock()
        step = self._step(now)
        if step.kind == "instructions":
            event_log.log_event(self.engine, INSTRUCTIONS_EVENT, session_id=self.session_id, now=now)
        elif step.kind in ("consent", "withdrawn", "declined"):
            raise self._fail("wrong_step", f"The instructions are not shown now (the current step is {step.id!r}).")
        return self._step(now)

    @participant_action
    def skip_practice(self) -> Step:
        """Experimenter: end the current practice block now (marked skipped)."""
        now = self.clock()
        step = self._step(now)
        if step.kind != "target" or step.target is None or step.target.block_kind != "practice":
            raise self._fail("wrong_step", f"There is no practice to skip (the current step is {step.id!r}).")
        if self.protocol.practice is not None and not self.protocol.practice.skippable:
            raise self._fail("protocol", "This protocol does not allow skipping the practice.")
        recording.skip_block(self.engine, self.session_id, step.target.block_id, {"method": step.method}, now=now)
        return self._step(now)

    # ---------------------------------------------------------------- attempts
    def _duplicate(self, action_key: Optional[str]) -> Optional[AttemptResult]:
        """The recorded result of `action_key` anywhere in the database (the duplicate rule of
        `db`), or None."""
        if not action_key:
            return None
        rec = recording.find_attempt(self.engine, action_key)
        if rec is None:
            return None
        return AttemptResult(rec.attempt, rec.target_status, {}, duplicate=True)

    def _read_for_action(self, action_key: Optional[str], target_id: Optional[int] = None,
                         **asked: Any) -> tuple[SessionState, Optional[AttemptResult]]:
        """The action's one read of the session, and the recorded result of `action_key` if this
        session already holds it (a repeated action: returned as it was, nothing recomputed). A
        recorded action under the same key that differs from this one (`asked`: the attempt fields
        the page sent, e.g. choice=1, latent=(0.2, -0.4)) is another view's: this one is refused as
        stale, nothing recorded."""
        state = self._reload()
        recorded = duplicates.recorded_in(state, action_key)
        if recorded is None:
            return state, None
        return state, self._same_or_stale(AttemptResult(recorded[0], recorded[1], {}, duplicate=True), target_id, asked)

    def _same_or_stale(self, dup: AttemptResult, target_id: Optional[int], asked: dict[str, Any]) -> AttemptResult:
        """`dup` if the recorded attempt is the action `asked` describes, else the stale refusal."""
        if not duplicates.same_action(dup.attempt, asked):
            raise self._stale(target_id if target_id is not None else dup.attempt.target_id)
        return dup

    def _record(self, step: Step, attempt: Attempt, trajectories: dict[str, np.ndarray], now: dt.datetime,
                **asked: Any) -> AttemptResult:
        """Commit one attempt on the current target at `now`; `db` closes the target if it ended."""
        attempt = replace(
            attempt, action_key=attempt.action_key or uuid.uuid4().hex,
            style_error=summary_error(attempt.outcomes), task_error=summary_task_error(attempt.outcomes),
        )
        try:
            rec = recording.record_attempt(self.engine, step.target.target_id, attempt, now=now)
        except ValueError as exc:
            # another view acted between this action's step check and its write: the same key was
            # recorded (return that result), or the target ended (this action is stale)
            dup = self._duplicate(attempt.action_key)
            if dup is not None:
                return self._same_or_stale(dup, step.target.target_id, asked)
            state = self._reload()
            target = next((t for b in state.blocks for t in b.targets if t.id == step.target.target_id), None)
            ended = isinstance(exc, (AttemptLimitReached, TargetFinished))
            if target is not None and (target.status != "open" or ended):
                raise self._stale(step.target.target_id) from exc
            raise
        result = AttemptResult(rec.attempt, rec.target_status, {} if rec.duplicate else trajectories,
                               duplicate=rec.duplicate)
        return self._same_or_stale(result, step.target.target_id, asked) if rec.duplicate else result

    def _score_driving(self, step: Step, trajectories: dict[str, np.ndarray]) -> tuple[list[Outcome], dict[str, str]]:
        res = self.resources
        t = step.target
        outcomes, problems = [], {}
        for task, states in trajectories.items():
            try:
                style = res.measure(states, task, res.dt)
            except ValueError as exc:  # an implausible decoded trajectory: recorded as a failed attempt
                problems[task] = str(exc)
                continue
            outcomes.append(score_style(task, style, t.style, t.tolerance))
        return outcomes, problems

    @participant_action
    def click(self, z: Sequence[float], action_key: Optional[str] = None, shown_at: Optional[dt.datetime] = None,
              *, target_id: Optional[int] = None, browser_times: BrowserTimes = None) -> AttemptResult:
        """PECAN 2D: decode `z` for every task, measure, score and record (kind "click").

        `target_id`: the target the page showed (refused as stale if it is no longer current);
        `browser_times`: (stimulus on screen, press) in the browser's epoch ms, the decision time's
        source when given (see `db.values.Attempt`). A click recorded under the same `action_key`
        at another point (another view's) refuses this one as stale."""
        state, dup = self._read_for_action(action_key, target_id, **duplicates.asked_latent(z))
        if dup is not None:
            return dup
        now = self.clock()
        step = self._require_target("square", now, target_id, state)
        try:
            zz = np.asarray(z, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            zz = np.array([np.nan])
        if zz.shape != (2,) or not np.all(np.isfinite(zz)) or np.any(np.abs(zz) > 1.0 + 1e-9):
            raise self._fail("outside_square", f"The click {list(np.atleast_1d(z)) if zz.size else z} is outside the square [-1, 1]²; nothing was recorded.")
        model = self._model(step.method)
        trajectories = model.decode_all(zz, self.protocol.tasks)
        outcomes, problems = self._score_driving(step, trajectories)
        success = len(outcomes) == len(self.protocol.tasks) and all(o.within for o in outcomes)
        attempt = Attempt(
            kind="click", is_real=True, latent=(float(zz[0]), float(zz[1])), outcomes=tuple(outcomes),
            success=success, shown_at=shown_at, action_key=action_key,
            details={"measure_errors": problems} if problems else None, **_browser(browser_times),
        )
        return self._record(step, attempt, trajectories, now, latent=attempt.latent)

    def _model(self, method: str):
        try:
            return self.resources.models[method]
        except KeyError:
            raise self._fail("models", f"No model is loaded for this interface ({self.label(method)}).") from None

    @participant_action
    def slider(
        self, value: float, task: str, preview: bool, action_key: Optional[str] = None, shown_at: Optional[dt.datetime] = None,
        *, target_id: Optional[int] = None, browser_times: BrowserTimes = None,
    ) -> AttemptResult:
        """Robot 1D: preview (sim attempt, measured from the decoded path) or execute (real attempt).

        `target_id`: the target the page showed (refused as stale if it is no longer current); an
        action recorded under the same `action_key` with another position, task or kind (another
        view's) refuses this one as stale."""
        asked = {"kind": "preview" if preview else "slider", "task": task, **duplicates.asked_latent([value])}
        state, dup = self._read_for_action(action_key, target_id, **asked)
        if dup is not None:
            return dup
        now = self.clock()
        step = self._require_target("slider", now, target_id, state)
        t = step.target
        try:
            v = float(value)
        except (TypeError, ValueError):
            v = math.nan
        if not math.isfinite(v) or abs(v) > 1.0 + 1e-9:
            raise self._fail("slider_range", f"The slider value {value!r} is outside [-1, 1]; nothing was recorded.")
        if task != t.task:
            raise self._fail("wrong_task", f"The current target is in task {t.task!r}, not {task!r}; nothing was recorded.")
        if preview and not t.preview_allowed:
            raise self._fail("preview_disabled", f"Preview is not available in task {task!r}; nothing was recorded.")
        res = self.resources
        path = self._model(step.method).decode_task(np.array([v]), task)
        kind = "preview" if preview else "slider"
        base = Attempt(kind=kind, is_real=not preview, task=task, latent=(v, None), shown_at=shown_at,
                       action_key=action_key, **_browser(browser_times))
        try:
            if preview:
                style, task_err = float(res.measure(path, task)), None
            else:
                executed = res.backend.execute(path, task)
                path, style, task_err = executed.executed_path, float(executed.style_cm), float(executed.task_error_cm)
        except ValueError as exc:  # e.g. a decoded path outside the joint limits: refused, recorded
            refused = replace(base, success=None if preview else False, details={"refused": str(exc)})
            return self._record(step, refused, {}, now, **asked)
        outcome = score_style(task, (style,), t.style, t.tolerance, task_err)
        # What the executed motion touched (the backend reports it; a real arm's driver may stop):
        # kept with the attempt so an experimenter can audit every contact with the participant.
        touched = [] if preview else list(getattr(executed, "contact_details", ()) or getattr(executed, "contacts", ()))
        attempt = replace(base, outcomes=(outcome,), success=None if preview else outcome.within,
                          details={"contacts": touched} if touched else None)
        return self._record(step, attempt, {task: np.asarray(path)}, now, **asked)

    # ---------------------------------------------------------------- APReL
    def _aprel_state(self) -> AprelState:
        if self._aprel is None:
            res = self.resources
            if not isinstance(res, DrivingResources) or res.pools is None or self.protocol.aprel is None:
                raise self._fail("models", "The preference pools for this session are not loaded.")
            self._aprel = AprelState(res, self.protocol.aprel, self._state.seed)
        return self._aprel

    @staticmethod
    def _query_context(step: Step) -> tuple[list[Attempt], tuple[str, str, int]]:
        answers = [a for a in step.target.history if a.kind == "query"]
        key = (step.method, step.target.block_kind, step.target.index)
        return answers, key

    @participant_action
    def next_query(self) -> Query:
        """The pair to show now (deterministic from the recorded answers of the current target)."""
        step = self._require_target("queries", self.clock())
        answers, key = self._query_context(step)
        return self._aprel_state().query(step.target.target_id, key, answers)

    @participant_action
    def answer_query(self, choice: int, action_key: Optional[str] = None, shown_at: Optional[dt.datetime] = None,
                     *, target_id: Optional[int] = None, browser_times: BrowserTimes = None,
                     pair: Optional[tuple[int, int]] = None) -> AttemptResult:
        """Record that A (0) or B (1) of the current query was preferred; score the learned behaviour.

        `target_id`: the target the page showed and `pair`: the (a, b) pool indices it showed (the
        answer is recorded against that pair; refused as stale if the target or the pair is no
        longer current). An answer recorded under the same `action_key` with another choice or
        pair (another view's) refuses this one as stale."""
        asked: dict[str, Any] = {"choice": choice} if choice in (0, 1) and not isinstance(choice, bool) else {}
        if pair is not None:
            asked["query"] = tuple(int(x) for x in pair)
        state, dup = self._read_for_action(action_key, target_id, **asked)
        if dup is not None:
            return dup
        now = self.clock()
        step = self._require_target("queries", now, target_id, state)
        if choice not in (0, 1) or isinstance(choice, bool):
            raise self._fail("bad_choice", f"The answer {choice!r} is not A (0) or B (1); nothing was recorded.")
        answers, key = self._query_context(step)
        aprel = self._aprel_state()
        q = aprel.query(step.target.target_id, key, answers)
        if pair is not None and (int(pair[0]), int(pair[1])) != (q.a, q.b):
            raise self._stale(step.target.target_id, step)  # the page showed another pair than the current one
        learned = aprel.learned_after(step.target.target_id, key, answers, (q.a, q.b), choice)
        res = self.resources
        outcomes = tuple(score_style(task, tuple(res.dataset_styles[i]), step.target.style, step.target.tolerance)
                         for task, i in learned.items())
        attempt = Attempt(
            kind="query", is_real=True, query=(q.a, q.b), choice=int(choice), outcomes=outcomes,
            success=all(o.within for o in outcomes), shown_at=shown_at, action_key=action_key,
            details={"learned": {k: int(v) for k, v in learned.items()}}, **_browser(browser_times),
        )
        trajectories = {task: res.dataset_states[i] for task, i in learned.items()}
        return self._record(step, attempt, trajectories, now, **asked)

    # ---------------------------------------------------------------- square helpers
    @participant_action
    def corners(self, method: Optional[str] = None) -> dict[tuple[float, float], dict[str, tuple[np.ndarray, tuple[float, ...]]]]:
        """The four corners' behaviours of the square: {z: {task: (states, measured style)}}."""
        method = method or self.step().method
        if method not in self._corners:
            res = self.resources
            model = self._model(method)
            out = {}
            for z in CORNERS:
                trajs = model.decode_all(np.array(z), self.protocol.tasks)
                out[z] = {}
                for task, states in trajs.items():
                    try:
                        style = tuple(float(x) for x in res.measure(states, task, res.dt))
                    except ValueError:
                        style = ()
                    out[z][task] = (states, style)
            self._corners[method] = out
        return self._corners[method]

    # ---------------------------------------------------------------- questionnaires
    @participant_action
    def submit_questionnaire(self, method: str, answers: dict[str, int], open_answers: Optional[dict[str, str]] = None) -> Step:
        """Validate and save the method's questionnaire, Likert and open answers in one transaction.

        The first complete submission wins: the same answers again (a double submit) are ignored;
        other answers for a questionnaire already submitted (another window) are refused with
        EngineError kind "already_submitted", nothing merged."""
        now = self.clock()
        step = self._step(now)
        done = method in self._state.questionnaires
        if not done and (step.kind != "questionnaire" or step.method != method):
            raise self._fail("wrong_step", f"The questionnaire about {self.label(method) if method in self._state.condition_order else method!r} is not shown now (the current step is {step.id!r}).")
        clean = {k: v for k, v in answers.items()}
        # NUL bytes stripped before the database (PostgreSQL refuses them in text)
        opens = {qid: strip_nul(text).strip() for qid, text in (open_answers or {}).items()
                 if isinstance(text, str) and strip_nul(text).strip()}
        if done:
            written, stored, stored_open = False, *questionnaires.questionnaire_answers(self.engine, self.session_id, method)
        else:
            try:
                surveys.validate_answers(self.instrument, self.protocol.id, clean)
            except ValueError as exc:
                raise self._fail("bad_answers", f"Please answer every statement: {exc}") from exc
            scales = {item: scale for item, _, scale in step.items}
            written, stored, stored_open = questionnaires.submit_questionnaire(
                self.engine, self.session_id, method, {k: int(v) for k, v in clean.items()}, scales, opens, now=now)
        if not written and (stored != clean or stored_open != opens):
            raise self._fail("already_submitted", "This questionnaire was already submitted (this session continues in "
                             "another window); the answers on this page were not saved.", method=method)
        return self._step(now)

    @participant_action
    def submit_final(self, preferred: Optional[str], comments: str = "") -> Step:
        """Save the preferred method and the final comments and complete the session, in one
        transaction. The first submission wins: the same answers again (a double submit) are
        ignored; other answers after the session completed (another view) are refused with
        EngineError kind "already_submitted", nothing changed."""
        now = self.clock()
        step = self._step(now)
        if step.kind == "done":
            self._refuse_other_final(preferred, comments)
            return step
        if step.kind != "final":
            raise self._fail("wrong_step", f"The final questions are not shown now (the current step is {step.id!r}).")
        if self.protocol.final.preferred and preferred not in self._state.condition_order:
            raise self._fail("bad_answers", "Please choose the interface you preferred.")
        qid = self.instrument.final_question.id
        final: dict[str, str] = {}
        comments = strip_nul(comments) if isinstance(comments, str) else ""
        if comments.strip():
            final["comments"] = comments.strip()
        if preferred is not None:
            final[qid] = preferred
        # answers + "completed" in one transaction; a second view's later submission writes nothing
        if not questionnaires.complete_session(self.engine, self.session_id, final, now=now):
            self._refuse_other_final(preferred, comments)
        return self._step(now)

    def _refuse_other_final(self, preferred: Optional[str], comments: Any) -> None:
        """After completion: the already_submitted refusal if these final answers are not the
        stored ones (another view submitted first); nothing if they are (a double submit)."""
        _, stored = questionnaires.questionnaire_answers(self.engine, self.session_id, "final")
        qid = self.instrument.final_question.id
        text = strip_nul(comments).strip() if isinstance(comments, str) else ""
        if stored.get(qid) != preferred or stored.get("comments", "") != text:
            raise self._fail("already_submitted", "The last questions were already answered (this session continues "
                             "in another window); the answers on this page were not saved.")
