"""Where a participant is: the steps of a protocol computed from a session's database rows.

`StepFlow` is the half of `SessionEngine` that turns the rows into a `Step`, creating blocks and
targets when they are first reached and closing targets/blocks whose end condition is met.
"""

from __future__ import annotations

import datetime as dt
from typing import Optional, Sequence

import numpy as np

from db import repository as repo
from study.engine import state as st
from study.engine.resources import RobotResources
from study.engine.steps import AttemptView, Step, TargetView, TaskOutcome
from study.engine.targets import block_rng, sample_style


def aware(t: dt.datetime) -> dt.datetime:
    """`t` as an aware UTC datetime (SQLite returns naive ones)."""
    return t if t.tzinfo is not None else t.replace(tzinfo=dt.timezone.utc)


class StepFlow:
    """Step computation; expects `engine`, `session_id`, `protocol`, `clock`, `_state`,
    `_reload()`, `resources`, `instrument`, `label()` and `_fail()` from `SessionEngine`."""

    def _compute(self, s: st.SessionState) -> Step:
        if s.status == "withdrawn" or s.withdrawn:
            return Step("withdrawn", "withdrawn")
        if s.status == "completed":
            return Step("done", "done")
        if st.CONSENT_EVENT not in s.events:
            return Step("consent", "consent")
        if st.INSTRUCTIONS_EVENT not in s.events:
            return Step("instructions", "instructions")
        for pos, method in enumerate(s.condition_order):
            if self.protocol.practice is not None:
                step = self._practice_step(s, pos, method)
                if step is not None:
                    return step
                s = self._state
            step = self._test_step(s, pos, method)
            if step is not None:
                return step
            s = self._state
            if self.protocol.questionnaire.get(method) and method not in s.questionnaires:
                return self._questionnaire_step(pos, method)
        return Step("final", "final", choices=s.condition_order, labels=tuple(self.label(m) for m in s.condition_order))

    def _practice_step(self, s: st.SessionState, pos: int, method: str) -> Optional[Step]:
        block = s.blocks.get((method, "practice"))
        if block is None:
            repo.start_block(self.engine, self.session_id, method, pos, "practice")
            block = self._reload().blocks[(method, "practice")]
        if block.ended_at is not None:
            return None
        elapsed = (self.clock() - aware(block.started_at)).total_seconds()
        remaining = self.protocol.practice.seconds - elapsed
        if remaining <= 0:
            repo.finish_block(self.engine, block.id)
            self._reload()
            return None
        target = block.targets[-1] if block.targets else None
        if target is not None and target.status == "open":
            target = self._settle_target(target)
        if target is None or target.status != "open":
            index = len(block.targets)
            spec_task = self.protocol.targets[0].task
            style = self._sample(block_rng(s.seed, method, "practice", index), spec_task)
            self._add_target(block.id, index, spec_task, style, None, self.protocol.targets[0].preview)
            block = self._reload().blocks[(method, "practice")]
            target = block.targets[-1]
        return self._target_step(pos, method, block, target, remaining)

    def _test_step(self, s: st.SessionState, pos: int, method: str) -> Optional[Step]:
        block = s.blocks.get((method, "test"))
        n = self.protocol.n_targets
        if block is None or len(block.targets) < n:
            if block is None:
                repo.start_block(self.engine, self.session_id, method, pos, "test")
            block_id = self._reload().blocks[(method, "test")].id
            rng = block_rng(s.seed, method, "test")
            index = 0
            for spec in self.protocol.targets:
                for _ in range(spec.count):
                    style = self._sample(rng, spec.task)
                    self._add_target(block_id, index, spec.task, style, self.protocol.attempt_limit, spec.preview)
                    index += 1
            block = self._reload().blocks[(method, "test")]
        if block.ended_at is not None:
            return None
        for target in block.targets:
            if target.status == "open":
                target = self._settle_target(target)
            if target.status == "open":
                return self._target_step(pos, method, block, target, None)
        repo.finish_block(self.engine, block.id)
        self._reload()
        return None

    def _settle_target(self, t: st.TargetState) -> st.TargetState:
        """Close an open target whose end condition is already met (heals an interrupted write)."""
        status = None
        if any(a.success for a in t.attempts):
            status = "succeeded"
        elif t.limit is not None and t.real_attempts >= t.limit:
            status = "exhausted"
        if status is None:
            return t
        repo.finish_target(self.engine, t.id, status)
        for block in self._reload().blocks.values():
            for nt in block.targets:
                if nt.id == t.id:
                    return nt
        return t

    def _sample(self, rng: np.random.Generator, task: Optional[str]) -> tuple[float, ...]:
        res = self.resources
        sp = self.protocol.sampling
        if isinstance(res, RobotResources):
            if task is None:
                raise self._fail("protocol", "robot targets must name a task in the protocol")
            demos = np.asarray(res.demo_styles.get(task, np.empty(0)), dtype=np.float64)
            return sample_style(rng, [tuple(res.style_range(task))], sp.margin, demos, sp.min_distance_from_demos)
        return sample_style(rng, [res.speed_range, res.gap_range], sp.margin, res.demo_styles, sp.min_distance_from_demos)

    def _add_target(self, block_id: int, index: int, task: Optional[str], style: Sequence[float], limit: Optional[int], preview: bool) -> None:
        tol = self.protocol.tolerance
        repo.add_target(
            self.engine, block_id, index, task, style[0], style[1] if len(style) > 1 else None,
            tol[0], tol[1] if len(tol) > 1 else None, limit, preview,
        )

    def _target_step(self, pos: int, method: str, block: st.BlockState, t: st.TargetState, remaining: Optional[float]) -> Step:
        def views(attempts: Sequence[st.AttemptState]) -> tuple[AttemptView, ...]:
            return tuple(
                AttemptView(
                    a.number, a.kind, a.is_real, a.latent, a.query, a.choice,
                    tuple(TaskOutcome(o.task, o.style, o.error, o.within, o.task_error) for o in a.outcomes),
                    a.success, a.task,
                )
                for a in attempts
            )

        history = views(t.attempts)
        earlier = views([a for o in block.targets if o.index < t.index for a in o.attempts])
        view = TargetView(
            target_id=t.id, block_id=block.id, block_kind=block.kind, index=t.index,
            n_targets=self.protocol.n_targets if block.kind == "test" else None,
            interface=self.protocol.interfaces[method], task=t.task, style=t.style,
            tolerance=t.tolerance, limit=t.limit, real_attempts=t.real_attempts, previews=t.previews,
            preview_allowed=t.preview_allowed, practice_remaining_s=remaining, history=history,
            earlier=earlier,
        )
        return Step("target", f"{method}/{block.kind}/{t.index}", method, pos, self.label(method), view)

    def _questionnaire_step(self, pos: int, method: str) -> Step:
        inst = self.instrument
        wanted = tuple(self.protocol.questionnaire[method])
        asked = tuple(sc.name if hasattr(sc, "name") else sc for sc in inst.studies.get(self.protocol.id, ()))
        if set(wanted) != set(asked):
            raise self._fail(
                "protocol",
                f"{self.protocol.path}: questionnaire.{method} lists scales {list(wanted)} but the "
                f"instrument {inst.path} asks {list(asked)} in study {self.protocol.id!r}",
            )
        items = tuple((it.id, it.text, sc) for sc in wanted for it in inst.scales[sc].items)
        opens = tuple((q.id, q.text) for q in inst.open_questions_for(self.protocol.id, method)) if self.protocol.comments else ()
        return Step("questionnaire", f"questionnaire/{method}", method, pos, self.label(method), items=items, open_questions=opens)

