"""Where a participant is: (session state, protocol, now) -> the step, or the write that must come first.

`plan` is a pure function of the database's `SessionState`: it never reads or writes the database.
When the state lacks something the protocol needs before a step can be shown — a block that was
not started, targets not yet created, a practice whose time is up, a target whose end was not
recorded — it returns that write (`StartBlock`, `AddTargets`, `FinishBlock`, `SettleTarget`); the
engine applies it with the same `now` and plans again on the new state. Target styles come from
the injected `sample(rng, task)` (the engine's resources know the style ranges and the demos).

Order: consent (or, declined, the decline page) → instructions → per method of the condition order: practice (if the protocol has
it) → test targets → the method's questionnaire → final.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from typing import Any, Callable, Optional, Union

import numpy as np

from db.values import (
    CONSENT_EVENT,
    INSTRUCTIONS_EVENT,
    BlockState,
    NewTarget,
    SessionState,
    TargetState,
    target_end_status,
)
from study.engine.steps import Step, TargetView
from study.engine.targets import block_rng
from study.protocols import Protocol

Sampler = Callable[[np.random.Generator, Optional[str]], tuple[float, ...]]


@dataclass(frozen=True)
class StartBlock:
    """Start the (method, kind) block at position `position` of the condition order."""

    method: str
    position: int
    kind: str


@dataclass(frozen=True)
class AddTargets:
    """Create these targets in block `block_id` (idempotent on their index)."""

    block_id: int
    targets: tuple[NewTarget, ...]


@dataclass(frozen=True)
class FinishBlock:
    """Close block `block_id` (practice time up, or every test target finished)."""

    block_id: int


@dataclass(frozen=True)
class SettleTarget:
    """Apply the target-ending rule to target `target_id` (heals an interrupted write)."""

    target_id: int


Write = Union[StartBlock, AddTargets, FinishBlock, SettleTarget]


class ProtocolMismatch(ValueError):
    """The protocol and the questionnaire instrument disagree (a configuration error)."""


def label(state: SessionState, method: str) -> str:
    """What the participant sees instead of the method id: "Interface 1", "Interface 2", …"""
    return f"Interface {state.condition_order.index(method) + 1}"


def _needs_settling(t: TargetState) -> bool:
    """An open target whose end condition is already met (the target-ending rule of `db`)."""
    any_success = any(a.success for a in t.attempts)
    return target_end_status(None, t.real_attempts, t.limit, any_success=any_success) != "open"


def plan(
    state: SessionState, protocol: Protocol, now: dt.datetime, *, sample: Sampler, instrument: Any
) -> Union[Step, Write]:
    """The step the participant is at, or the write needed first (see the module docstring)."""
    if state.status == "withdrawn" or state.withdrawn:
        return Step("withdrawn", "withdrawn")
    if state.status == "declined":  # no consent: nothing more is shown or recorded
        return Step("declined", "declined")
    if state.status == "completed":
        return Step("done", "done")
    if CONSENT_EVENT not in state.events:
        return Step("consent", "consent")
    if INSTRUCTIONS_EVENT not in state.events:
        return Step("instructions", "instructions")
    for pos, method in enumerate(state.condition_order):
        if protocol.practice is not None:
            out = _practice(state, protocol, now, pos, method, sample)
            if out is not None:
                return out
        out = _test(state, protocol, pos, method, sample)
        if out is not None:
            return out
        if protocol.questionnaire.get(method) and method not in state.questionnaires:
            return _questionnaire_step(state, protocol, instrument, pos, method)
    return Step("final", "final", choices=state.condition_order,
                labels=tuple(label(state, m) for m in state.condition_order))


def _practice(state: SessionState, protocol: Protocol, now: dt.datetime, pos: int, method: str,
              sample: Sampler) -> Optional[Union[Step, Write]]:
    block = state.block(method, "practice")
    if block is None:
        return StartBlock(method, pos, "practice")
    if block.ended_at is not None:
        return None
    remaining = protocol.practice.seconds - (now - block.started_at).total_seconds()
    if remaining <= 0:
        return FinishBlock(block.id)
    target = block.targets[-1] if block.targets else None
    if target is not None and target.status == "open" and _needs_settling(target):
        return SettleTarget(target.id)
    if target is None or target.status != "open":
        index = len(block.targets)
        spec = protocol.targets[0]
        style = sample(block_rng(state.seed, method, "practice", index), spec.task)
        return AddTargets(block.id, (NewTarget(index=index, task=spec.task, style=style,
                                               tolerance=protocol.tolerance, limit=None,
                                               preview_allowed=spec.preview),))
    return _target_step(state, protocol, pos, method, block, target, remaining)


def _test(state: SessionState, protocol: Protocol, pos: int, method: str,
          sample: Sampler) -> Optional[Union[Step, Write]]:
    block = state.block(method, "test")
    if block is None:
        return StartBlock(method, pos, "test")
    if len(block.targets) < protocol.n_targets:
        rng = block_rng(state.seed, method, "test")
        new, index = [], 0
        for spec in protocol.targets:
            for _ in range(spec.count):
                new.append(NewTarget(index=index, task=spec.task, style=sample(rng, spec.task),
                                     tolerance=protocol.tolerance, limit=protocol.attempt_limit,
                                     preview_allowed=spec.preview))
                index += 1
        return AddTargets(block.id, tuple(new))
    if block.ended_at is not None:
        return None
    for target in block.targets:
        if target.status == "open":
            if _needs_settling(target):
                return SettleTarget(target.id)
            return _target_step(state, protocol, pos, method, block, target, None)
    return FinishBlock(block.id)


def _target_step(state: SessionState, protocol: Protocol, pos: int, method: str, block: BlockState,
                 t: TargetState, remaining: Optional[float]) -> Step:
    earlier = tuple(a for o in block.targets if o.index < t.index for a in o.attempts)
    view = TargetView(
        target_id=t.id, block_id=block.id, block_kind=block.kind, index=t.index,
        n_targets=protocol.n_targets if block.kind == "test" else None,
        interface=protocol.interfaces[method], task=t.task, style=t.style,
        tolerance=t.tolerance, limit=t.limit, real_attempts=t.real_attempts, previews=t.previews,
        preview_allowed=t.preview_allowed, practice_remaining_s=remaining, history=t.attempts,
        earlier=earlier,
    )
    return Step("target", f"{method}/{block.kind}/{t.index}", method, pos, label(state, method), view)


def _questionnaire_step(state: SessionState, protocol: Protocol, inst: Any, pos: int, method: str) -> Step:
    wanted = tuple(protocol.questionnaire[method])
    asked = tuple(sc.name if hasattr(sc, "name") else sc for sc in inst.studies.get(protocol.id, ()))
    if set(wanted) != set(asked):
        raise ProtocolMismatch(
            f"{protocol.path}: questionnaire.{method} lists scales {list(wanted)} but the "
            f"instrument {inst.path} asks {list(asked)} in study {protocol.id!r}"
        )
    words = protocol.study_domain.words  # "{agent}" -> "car" in the driving studies
    try:
        items = tuple((it.id, it.worded(words), sc) for sc in wanted for it in inst.scales[sc].items)
    except KeyError as exc:
        raise ProtocolMismatch(f"{inst.path}: an item of study {protocol.id!r} uses the placeholder {{{exc.args[0]}}}, "
                               f"which the {protocol.domain} domain does not define") from None
    opens = tuple((q.id, q.text) for q in inst.open_questions_for(protocol.id, method)) if protocol.comments else ()
    return Step("questionnaire", f"questionnaire/{method}", method, pos, label(state, method),
                items=items, open_questions=opens)
