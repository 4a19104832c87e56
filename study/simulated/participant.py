"""One simulated participant driving a `study.engine.SessionEngine` from consent to the thank-you page.

Every action goes through the engine exactly as the app's pages call it (so it is recorded, scored
and limited by the same code). The participant's randomness comes from one `SeedSequence`, split
into independent streams: 0 clicker (perception + motor noise), 1 slider user, 2 APReL responder,
3 questionnaire, 4 think times. Each action is sent with `shown_at` = the engine's clock − a log-normal think time, so
the recorded decision time is the simulated think time (plus, with the real clock, the time between
the two clock readings), and every timestamp stays on the engine's clock (shown_at < acted_at).
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from study.engine import SessionEngine, Step
from study.simulated.axes import StyleAxes
from study.simulated.clicker import PecanClicker
from study.simulated.params import ParticipantParams
from study.simulated.questionnaire import SurveyAnswerer, experience_quality
from study.simulated.responder import AprelResponder
from study.simulated.slider import SliderUser

# median think time before each kind of action (seconds); log-normal with sd 0.4 in log units
THINK_S = {"page": 20.0, "click": 6.0, "preview": 5.0, "execute": 4.0, "query": 5.0, "questionnaire": 90.0}
MAX_ACTIONS = 2000  # a session that needs more actions than this is stuck (an engine bug)


@dataclass
class MethodLog:
    """What the participant experienced with one method's test targets."""

    attempts: list[int] = field(default_factory=list)  # real attempts per finished target
    successes: list[bool] = field(default_factory=list)
    practice_actions: int = 0


class SimulatedParticipant:
    """A participant model (`params`) with its own seeded random streams."""

    def __init__(self, params: ParticipantParams, seed: np.random.SeedSequence) -> None:
        self.params = params
        streams = [np.random.default_rng(s) for s in seed.spawn(5)]
        self._rng_click, self._rng_slider, self._rng_query, self._rng_survey, self._rng_time = streams
        self.survey = SurveyAnswerer(params, self._rng_survey)
        self.logs: dict[str, MethodLog] = {}
        self._clickers: dict[str, PecanClicker] = {}
        self._sliders: dict[str, SliderUser] = {}
        self._responder: Optional[AprelResponder] = None

    # ------------------------------------------------------------------ helpers
    def _think(self, kind: str, eng: SessionEngine) -> dt.datetime:
        """When the page was shown: a simulated think time (s) before the engine clock's now."""
        seconds = THINK_S[kind] * float(np.exp(self._rng_time.normal(0.0, 0.4)))
        return eng.clock() - dt.timedelta(seconds=seconds)

    @staticmethod
    def _driving_axes(eng: SessionEngine) -> StyleAxes:
        return StyleAxes.from_ranges(eng.resources.style_ranges(None))

    @staticmethod
    def _robot_axes(eng: SessionEngine):
        res = eng.resources
        return lambda task: StyleAxes.from_ranges(res.style_ranges(task))

    def _ended(self, step: Step, status: str, real_attempts: int) -> None:
        if step.target.block_kind == "test" and status != "open":
            log = self.logs.setdefault(step.method, MethodLog())
            log.attempts.append(real_attempts)
            log.successes.append(status == "succeeded")

    # ------------------------------------------------------------------ actions per interface
    def _click(self, eng: SessionEngine, step: Step) -> None:
        t = step.target
        clicker = self._clickers.get(step.method)
        if clicker is None:
            clicker = PecanClicker(self.params, self._rng_click, self._driving_axes(eng), eng.protocol.tasks)
            self._clickers[step.method] = clicker
        if not clicker.ready:
            clicker.see_corners(eng.corners(step.method))
        z = clicker.choose(t.target_id, t.style, t.tolerance)
        shown = self._think("click", eng)
        res = eng.click(z, action_key=f"{eng.participant_code}:{step.id}:c{t.real_attempts}", shown_at=shown)
        clicker.observe(z, res.outcomes)
        self._ended(step, res.target_status, t.real_attempts + 1)

    def _slide(self, eng: SessionEngine, step: Step) -> None:
        t = step.target
        user = self._sliders.get(step.method)
        if user is None:
            user = self._sliders[step.method] = SliderUser(self.params, self._rng_slider, self._robot_axes(eng))
        preview, v = user.act(t.target_id, t.task, t.style[0], t.tolerance[0], t.preview_allowed, t.previews)
        shown = self._think("preview" if preview else "execute", eng)
        key = f"{eng.participant_code}:{step.id}:{'p' if preview else 'x'}{t.previews if preview else t.real_attempts}"
        res = eng.slider(v, t.task, preview, action_key=key, shown_at=shown)
        if res.outcomes:  # a refused motion (e.g. outside the joint limits) has no outcome to learn from
            user.observe(t.target_id, t.task, v, res.outcomes[0].style[0], preview)
        self._ended(step, res.target_status, t.real_attempts + (0 if preview else 1))

    def _query(self, eng: SessionEngine, step: Step) -> None:
        t = step.target
        if self._responder is None:
            self._responder = AprelResponder(self.params.rationality, self._rng_query, self._driving_axes(eng))
        q = eng.next_query()
        choice = self._responder.answer(q.style_a, q.style_b, t.style)
        shown = self._think("query", eng)
        res = eng.answer_query(choice, action_key=f"{eng.participant_code}:{step.id}:q{t.real_attempts}", shown_at=shown)
        self._ended(step, res.target_status, t.real_attempts + 1)

    def _questionnaire(self, eng: SessionEngine, step: Step) -> None:
        log = self.logs.get(step.method, MethodLog())
        rate = float(np.mean(log.successes)) if log.successes else 0.0
        mean_att = float(np.mean(log.attempts)) if log.attempts else float(eng.protocol.attempt_limit or 1)
        self.survey.form_attitude(step.method, experience_quality(rate, mean_att, eng.protocol.attempt_limit))
        reverse = {i: it.reverse for i, it in eng.instrument.items.items()}
        answers = self.survey.answers(step.method, step.items, reverse)
        opens = {qid: f"(simulated) reached {sum(log.successes)} of {len(log.successes)} targets" for qid, _ in step.open_questions[:1]}
        self._think("questionnaire", eng)
        eng.submit_questionnaire(step.method, answers, opens)

    # ------------------------------------------------------------------ the session
    def run(self, eng: SessionEngine) -> int:
        """Drive the session to `done`; returns the number of actions taken (RuntimeError if stuck)."""
        for n in range(MAX_ACTIONS):
            step = eng.step()
            if step.kind == "done":
                return n
            if step.kind == "withdrawn":
                raise RuntimeError(f"participant {eng.participant_code} is withdrawn")
            self._act(eng, step)
        raise RuntimeError(f"participant {eng.participant_code}'s session did not end after {MAX_ACTIONS} actions")

    def _act(self, eng: SessionEngine, step: Step) -> None:
        if step.kind == "consent":
            self._think("page", eng)
            eng.accept_consent()
        elif step.kind == "instructions":
            self._think("page", eng)
            eng.finish_instructions()
        elif step.kind == "target":
            if step.target.block_kind == "practice":
                log = self.logs.setdefault(step.method, MethodLog())
                if log.practice_actions >= self.params.practice_attempts:
                    eng.skip_practice()  # the experimenter ends practice (docs/pilot.md)
                    return
                log.practice_actions += 1
            {"square": self._click, "slider": self._slide, "queries": self._query}[step.target.interface](eng, step)
        elif step.kind == "questionnaire":
            self._questionnaire(eng, step)
        elif step.kind == "final":
            self._think("page", eng)
            choice = self.survey.preferred(step.choices) if eng.protocol.final.preferred else None
            eng.submit_final(choice, comments="(simulated participant)")
        else:
            raise RuntimeError(f"unexpected step {step.kind!r}")

    def summary(self) -> dict[str, Any]:
        """Per method: targets, successes, mean real attempts (test blocks), and the attitude."""
        return {
            m: {"targets": len(log.attempts), "successes": int(sum(log.successes)),
                "mean_attempts": float(np.mean(log.attempts)) if log.attempts else None,
                "attitude": self.survey.attitudes.get(m)}
            for m, log in self.logs.items()
        }
