"""`SessionEngine`: one participant's session, driven by the app or a simulated participant.

The actions live here; the step computation is `study.engine.flow.StepFlow`.

State lives in the database only (see docs/engine.md): `step()` recomputes where the participant is
from the rows, creating blocks and targets when first reached and closing targets/blocks whose end
condition is already met (so a crash between two writes heals on the next `step()`).
"""

from __future__ import annotations

import datetime as dt
import math
import uuid
from typing import Any, Callable, Optional, Sequence

import numpy as np
from sqlalchemy.engine import Engine

from db import repository as repo
from db.session import make_engine
from study.engine import state as st
from study.engine.aprel import AprelState
from study.engine.errors import EngineError
from study.engine.flow import StepFlow, aware
from study.engine.resources import DrivingResources, RobotResources
from study.engine.scoring import score_style, summary_error
from study.engine.steps import AttemptResult, Query, Step, TaskOutcome
from study.protocols import Protocol, load_protocol

CORNERS = ((-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0))


def utcnow() -> dt.datetime:
    """Current time, timezone-aware UTC."""
    return dt.datetime.now(dt.timezone.utc)


class SessionEngine(StepFlow):
    """Headless, database-backed session of one participant (see docs/engine.md)."""

    def __init__(
        self,
        engine: Engine,
        session_id: int,
        protocol: Protocol,
        *,
        resources: DrivingResources | RobotResources | None = None,
        clock: Callable[[], dt.datetime] = utcnow,
        instrument: Any = None,
    ) -> None:
        self.engine = engine
        self.session_id = session_id
        self.protocol = protocol
        self.clock = clock
        self._resources = resources
        self._instrument = instrument
        self._aprel: Optional[AprelState] = None
        self._corners: dict[str, dict] = {}
        self._state = st.load_state(engine, session_id)

    # ---------------------------------------------------------------- opening
    @classmethod
    def open(
        cls,
        db: str | Engine,
        token: str,
        *,
        resources: DrivingResources | RobotResources | None = None,
        clock: Callable[[], dt.datetime] = utcnow,
        instrument: Any = None,
    ) -> "SessionEngine":
        """The session of participant `token`; EngineError (and an event) if the token is unusable."""
        engine = db if isinstance(db, Engine) else make_engine(db)
        sid = st.find_session_id(engine, token) if isinstance(token, str) and token.strip() else None
        if sid is None:
            shown = token[:6] + "…" if isinstance(token, str) and token else repr(token)
            msg = "This participant link is not valid (unknown or expired token). Please ask the experimenter for a new link."
            repo.log_event(engine, "error", msg, payload={"reason": "bad_token", "token_prefix": shown})
            raise EngineError(msg, "bad_token")
        state = st.load_state(engine, sid)
        try:
            protocol = load_protocol(state.study_id)
        except ValueError as exc:
            msg = f"The protocol of this session cannot be used: {exc}"
            repo.log_event(engine, "error", msg, session_id=sid, payload={"reason": "protocol"})
            raise EngineError(msg, "protocol") from exc
        return cls(engine, sid, protocol, resources=resources, clock=clock, instrument=instrument)

    # ---------------------------------------------------------------- helpers
    def _fail(self, reason: str, message: str, **payload: Any) -> EngineError:
        """Log an error event for this session and return the EngineError to raise."""
        repo.log_event(
            self.engine, "error", message, session_id=self.session_id,
            payload={"reason": reason, "step": self._state.current_step, **payload},
        )
        return EngineError(message, reason)

    def log(self, kind: str, message: Optional[str] = None, **payload: Any) -> None:
        """Write an event of this session (e.g. page_shown)."""
        repo.log_event(self.engine, kind, message, session_id=self.session_id, payload=payload or None)

    @property
    def state(self) -> st.SessionState:
        """The last state read from the database."""
        return self._state

    @property
    def participant_code(self) -> str:
        return self._state.code

    @property
    def resources(self) -> DrivingResources | RobotResources:
        """Models and measures, loaded on first use (EngineError + event if they fail to load)."""
        if self._resources is None:
            from study import models_store

            try:
                self._resources = models_store.load_resources(self.protocol, self._state.code)
            except Exception as exc:  # a corrupt or missing model file must not crash the page
                raise self._fail("models", f"The models for this session could not be loaded: {exc}") from exc
        return self._resources

    @property
    def instrument(self) -> Any:
        if self._instrument is None:
            import surveys

            self._instrument = surveys.load_instrument()
        return self._instrument

    def _reload(self) -> st.SessionState:
        self._state = st.load_state(self.engine, self.session_id)
        return self._state

    def label(self, method: str) -> str:
        """What the participant sees instead of the method id: "Interface 1", "Interface 2", …"""
        return f"Interface {self._state.condition_order.index(method) + 1}"

    # ---------------------------------------------------------------- where are we
    def step(self) -> Step:
        """Where the participant is, computed from the database (creating blocks/targets on entry)."""
        state = self._reload()
        step = self._compute(state)
        if self._state.current_step != step.id:
            repo.set_current_step(self.engine, self.session_id, step.id)
            self._reload()
        return step

    def _require_target(self, interface: str) -> Step:
        step = self.step()
        if step.kind != "target" or step.target is None or step.target.interface != interface:
            raise self._fail("wrong_step", f"This action is not available now (the current step is {step.id!r}).", interface=interface)
        return step

    # ---------------------------------------------------------------- fixed pages
    def accept_consent(self) -> Step:
        """The participant agreed to take part; starts the session."""
        step = self.step()
        if step.kind == "consent":
            self.log(st.CONSENT_EVENT)
            repo.set_session_status(self.engine, self.session_id, "in_progress")
        elif step.kind == "withdrawn":
            raise self._fail("withdrawn", "This session has ended; nothing was recorded.")
        return self.step()

    def finish_instructions(self) -> Step:
        """The participant read the instructions."""
        step = self.step()
        if step.kind == "instructions":
            self.log(st.INSTRUCTIONS_EVENT)
        elif step.kind in ("consent", "withdrawn"):
            raise self._fail("wrong_step", f"The instructions are not shown now (the current step is {step.id!r}).")
        return self.step()

    def skip_practice(self) -> Step:
        """Experimenter: end the current practice block now (marked skipped)."""
        step = self.step()
        if step.kind != "target" or step.target is None or step.target.block_kind != "practice":
            raise self._fail("wrong_step", f"There is no practice to skip (the current step is {step.id!r}).")
        if self.protocol.practice is not None and not self.protocol.practice.skippable:
            raise self._fail("protocol", "This protocol does not allow skipping the practice.")
        repo.finish_block(self.engine, step.target.block_id, skipped=True)
        self.log("practice_skipped", method=step.method)
        return self.step()

    # ---------------------------------------------------------------- attempts
    def _duplicate(self, action_key: Optional[str]) -> Optional[AttemptResult]:
        if not action_key:
            return None
        a = st.find_attempt(self.engine, action_key)
        if a is None:
            return None
        t = self._target_status(a.target_id)
        outs = tuple(TaskOutcome(o.task, o.style, o.error, o.within, o.task_error) for o in a.outcomes)
        return AttemptResult(
            a.id, a.number, a.kind, a.is_real, a.latent, a.query, a.choice, outs, bool(a.success),
            a.style_error, a.task_error, t, {}, duplicate=True, details=a.details,
        )

    def _target_status(self, target_id: int) -> str:
        for block in self._reload().blocks.values():
            for t in block.targets:
                if t.id == target_id:
                    return t.status
        return "unknown"

    def _record(
        self,
        step: Step,
        kind: str,
        is_real: bool,
        outcomes: Sequence[TaskOutcome],
        success: Optional[bool],
        action_key: Optional[str],
        shown_at: Optional[dt.datetime],
        trajectories: dict[str, np.ndarray],
        *,
        task: Optional[str] = None,
        latent: tuple[Optional[float], Optional[float]] = (None, None),
        query: tuple[Optional[int], Optional[int]] = (None, None),
        choice: Optional[int] = None,
        details: Optional[dict[str, Any]] = None,
    ) -> AttemptResult:
        """Commit one attempt with its outcomes, close the target if it ended, return the result."""
        t = step.target
        key = action_key or uuid.uuid4().hex
        acted = self.clock()
        decision_ms = max(0.0, (acted - aware(shown_at)).total_seconds() * 1000.0) if shown_at else None
        task_errors = [o.task_error for o in outcomes if o.task_error is not None]
        repo.record_attempt(
            self.engine, t.target_id, kind, is_real, task=task, latent=latent, query=query, choice=choice,
            outcomes=[
                repo.OutcomeIn(o.task, o.style[0], o.style[1] if len(o.style) > 1 else None, o.error, o.task_error, o.within)
                for o in outcomes
            ],
            style_error=summary_error(outcomes), task_error=float(np.mean(task_errors)) if task_errors else None,
            success=success, shown_at=shown_at, decision_time_ms=decision_ms, action_key=key, details=details,
        )
        rec = st.find_attempt(self.engine, key)
        real = t.real_attempts + (1 if is_real else 0)
        status = "open"
        if success:
            status = "succeeded"
        elif is_real and t.limit is not None and real >= t.limit:
            status = "exhausted"
        if status != "open":
            repo.finish_target(self.engine, t.target_id, status)
        return AttemptResult(
            rec.id, rec.number, kind, is_real, latent, query, choice, tuple(outcomes), bool(success),
            rec.style_error, rec.task_error, status, trajectories, details=details,
        )

    def _score_driving(self, step: Step, trajectories: dict[str, np.ndarray]) -> tuple[list[TaskOutcome], dict[str, str]]:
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

    def click(self, z: Sequence[float], action_key: Optional[str] = None, shown_at: Optional[dt.datetime] = None) -> AttemptResult:
        """PECAN 2D: decode `z` for every task, measure, score and record (kind "click")."""
        dup = self._duplicate(action_key)
        if dup is not None:
            return dup
        step = self._require_target("square")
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
        return self._record(
            step, "click", True, outcomes, success, action_key, shown_at, trajectories,
            latent=(float(zz[0]), float(zz[1])), details={"measure_errors": problems} if problems else None,
        )

    def _model(self, method: str):
        try:
            return self.resources.models[method]
        except KeyError:
            raise self._fail("models", f"No model is loaded for this interface ({self.label(method)}).") from None

    def slider(
        self, value: float, task: str, preview: bool, action_key: Optional[str] = None, shown_at: Optional[dt.datetime] = None
    ) -> AttemptResult:
        """Robot 1D: preview (sim attempt, measured from the decoded path) or execute (real attempt)."""
        dup = self._duplicate(action_key)
        if dup is not None:
            return dup
        step = self._require_target("slider")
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
        try:
            if preview:
                style, task_err = float(res.measure(path, task)), None
            else:
                executed = res.backend.execute(path, task)
                path, style, task_err = executed.executed_path, float(executed.style_cm), float(executed.task_error_cm)
        except ValueError as exc:  # e.g. a decoded path outside the joint limits: refused, recorded
            return self._record(
                step, "preview" if preview else "slider", not preview, [], None if preview else False,
                action_key, shown_at, {}, task=task, latent=(v, None), details={"refused": str(exc)},
            )
        outcome = score_style(task, (style,), t.style, t.tolerance, task_err)
        # What the executed motion touched (the backend reports it; a real arm's driver may stop):
        # kept with the attempt so an experimenter can audit every contact with the participant.
        touched = [] if preview else list(getattr(executed, "contact_details", ()) or getattr(executed, "contacts", ()))
        return self._record(
            step, "preview" if preview else "slider", not preview, [outcome],
            None if preview else outcome.within, action_key, shown_at, {task: np.asarray(path)},
            task=task, latent=(v, None), details={"contacts": touched} if touched else None,
        )

    # ---------------------------------------------------------------- APReL
    def _aprel_state(self) -> AprelState:
        if self._aprel is None:
            res = self.resources
            if not isinstance(res, DrivingResources) or res.pools is None or self.protocol.aprel is None:
                raise self._fail("models", "The preference pools for this session are not loaded.")
            self._aprel = AprelState(res, self.protocol.aprel, self._state.seed)
        return self._aprel

    def _query_context(self, step: Step) -> tuple[list[st.AttemptState], tuple[str, str, int]]:
        answers = [a for a in step.target.history if a.kind == "query"]
        key = (step.method, step.target.block_kind, step.target.index)
        return answers, key

    def next_query(self) -> Query:
        """The pair to show now (deterministic from the recorded answers of the current target)."""
        step = self._require_target("queries")
        answers, key = self._query_context(step)
        return self._aprel_state().query(step.target.target_id, key, answers)

    def answer_query(self, choice: int, action_key: Optional[str] = None, shown_at: Optional[dt.datetime] = None) -> AttemptResult:
        """Record that A (0) or B (1) of the current query was preferred; score the learned behaviour."""
        dup = self._duplicate(action_key)
        if dup is not None:
            return dup
        step = self._require_target("queries")
        if choice not in (0, 1) or isinstance(choice, bool):
            raise self._fail("bad_choice", f"The answer {choice!r} is not A (0) or B (1); nothing was recorded.")
        answers, key = self._query_context(step)
        aprel = self._aprel_state()
        q = aprel.query(step.target.target_id, key, answers)
        learned = aprel.learned_after(step.target.target_id, key, answers, (q.a, q.b), choice)
        res = self.resources
        outcomes = [score_style(task, tuple(res.dataset_styles[i]), step.target.style, step.target.tolerance) for task, i in learned.items()]
        success = all(o.within for o in outcomes)
        trajectories = {task: res.dataset_states[i] for task, i in learned.items()}
        return self._record(
            step, "query", True, outcomes, success, action_key, shown_at, trajectories,
            query=(q.a, q.b), choice=int(choice), details={"learned": {k: int(v) for k, v in learned.items()}},
        )

    # ---------------------------------------------------------------- square helpers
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
    def submit_questionnaire(self, method: str, answers: dict[str, int], open_answers: Optional[dict[str, str]] = None) -> Step:
        """Validate and save the method's questionnaire (a double submit is ignored)."""
        step = self.step()
        if method in self._state.questionnaires:
            return step
        if step.kind != "questionnaire" or step.method != method:
            raise self._fail("wrong_step", f"The questionnaire about {self.label(method) if method in self._state.condition_order else method!r} is not shown now (the current step is {step.id!r}).")
        import surveys

        clean = {k: v for k, v in answers.items()}
        try:
            surveys.validate_answers(self.instrument, self.protocol.id, clean)
        except ValueError as exc:
            raise self._fail("bad_answers", f"Please answer every statement: {exc}") from exc
        scales = {item: scale for item, _, scale in step.items}
        for qid, text in (open_answers or {}).items():
            if text and text.strip() and (method, qid) not in self._state.open_answers:
                repo.save_open_answer(self.engine, self.session_id, method, qid, text.strip())
        repo.save_questionnaire(self.engine, self.session_id, method, {k: int(v) for k, v in clean.items()}, scales)
        return self.step()

    def submit_final(self, preferred: Optional[str], comments: str = "") -> Step:
        """Save the preferred method and the final comments; completes the session."""
        step = self.step()
        if step.kind == "done":
            return step
        if step.kind != "final":
            raise self._fail("wrong_step", f"The final questions are not shown now (the current step is {step.id!r}).")
        if self.protocol.final.preferred and preferred not in self._state.condition_order:
            raise self._fail("bad_answers", "Please choose the interface you preferred.")
        qid = self.instrument.final_question.id
        if comments and comments.strip() and ("final", "comments") not in self._state.open_answers:
            repo.save_open_answer(self.engine, self.session_id, "final", "comments", comments.strip())
        if preferred is not None and ("final", qid) not in self._state.open_answers:
            repo.save_open_answer(self.engine, self.session_id, "final", qid, preferred)
        repo.set_session_status(self.engine, self.session_id, "completed")
        return self.step()
