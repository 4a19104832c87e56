"""Recording the task: a session's blocks (one per method and kind), their targets and the
attempts on them, with the study's rules applied in the write that meets them.

- the attempt limit: a real attempt beyond the target's `attempt_limit` is refused
  (`db.errors.AttemptLimitReached`; previews are not counted);
- the target-ending rule (`db.values.target_end_status`): `record_attempt` closes the target in
  the attempt's own transaction; `settle_target` heals one whose end was not recorded;
- the duplicate rule: an attempt sent again with an action key recorded before returns the earlier
  attempt unchanged (`Recorded.duplicate`), nothing new is written.

Every write is one short transaction (`db.session.run_write`); bad input raises ValueError before
anything is written. Reads return the plain values of `db.values` (`BlockState`, `TargetState`,
`Attempt`), the same ones `db.study_sessions.load_session_state` gives the engine.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Mapping, Sequence
from typing import Any, Optional

from sqlalchemy import Engine, func, insert, select
from sqlalchemy.orm import Session as OrmSession
from sqlalchemy.orm import selectinload

from db import validation as v
from db.errors import (
    ActionKeyReused,
    AttemptLimitReached,
    SessionGone,
    TargetFinished,
    UnknownBlock,
    UnknownTarget,
)
from db.lookups import session_row
from db.models import Attempt as AttemptRow
from db.models import AttemptOutcome, Block, Event, Target, as_utc
from db.session import run_write, session_scope
from db.study_sessions import load_session_state
from db.values import (
    Attempt,
    BlockState,
    NewTarget,
    Outcome,
    Recorded,
    TargetState,
    style_columns,
    style_tuple,
    target_end_status,
)

BLOCK_KINDS = ("practice", "test")
TARGET_END_STATUSES = ("succeeded", "exhausted")
ATTEMPT_KINDS = ("click", "slider", "preview", "query")


def start_block(
    engine: Engine, session_id: int, method: str, position: int, kind: str, *, now: dt.datetime
) -> int:
    """The block of (session, method, kind), created if new and started at `now`; returns its id
    (idempotent: an existing block keeps its start)."""
    v.one_of(kind, BLOCK_KINDS, "block kind")
    v.integer(position, "position", minimum=0)
    v.identifier(method, "method")
    now = v.moment(now)

    def write(s: OrmSession) -> int:
        session = session_row(s, session_id)
        if method not in session.condition_order:
            raise ValueError(
                f"method {method!r} is not a condition of session {session_id} "
                f"({', '.join(session.condition_order)})"
            )
        block_id = s.scalar(
            select(Block.id).where(
                Block.session_id == session_id, Block.method == method, Block.kind == kind
            )
        )
        if block_id is not None:
            return block_id
        block = Block(session_id=session_id, method=method, position=int(position), kind=kind,
                      started_at=now)
        s.add(block)
        s.flush()
        return block.id

    return run_write(engine, write)


def finish_block(engine: Engine, block_id: int, skipped: bool = False, *, now: dt.datetime) -> None:
    """Stamp a block's end at `now` (kept if already set); `skipped` marks practice skipped by the
    experimenter."""
    v.flag(skipped, "skipped")
    now = v.moment(now)

    def write(s: OrmSession) -> None:
        block = s.get(Block, v.integer(block_id, "block_id"))
        if block is None:
            raise UnknownBlock(f"unknown block id {block_id}")
        block.ended_at = block.ended_at or now
        block.skipped = bool(skipped) or block.skipped

    run_write(engine, write)


def skip_block(engine: Engine, session_id: int, block_id: int, payload: Optional[dict[str, Any]] = None,
               *, now: dt.datetime) -> None:
    """The experimenter skipped a (practice) block: its end, the skipped mark and the
    "practice_skipped" event in one transaction (a crash leaves both or neither; a second call on a
    block already skipped writes nothing)."""
    if payload is not None:
        v.json_value(payload, "payload")
    now = v.moment(now)

    def write(s: OrmSession) -> None:
        block = s.get(Block, v.integer(block_id, "block_id"), with_for_update=True)
        if block is None or block.session_id != session_id:
            raise UnknownBlock(f"unknown block id {block_id} of session {session_id}")
        if block.skipped:
            return
        block.ended_at = block.ended_at or now
        block.skipped = True
        s.add(Event(session_id=session_id, kind="practice_skipped", payload=payload, created_at=now))

    run_write(engine, write)


def _target_values(t: NewTarget) -> dict[str, Any]:
    """A NewTarget checked and laid out as the target row's columns (ValueError on bad input)."""
    if not isinstance(t, NewTarget):
        raise ValueError(f"targets must be NewTarget values, got {type(t).__name__}")
    v.integer(t.index, "target index", minimum=0)
    if t.task is not None:
        v.identifier(t.task, "task")
    style_1, style_2 = style_columns(t.style)
    tol_1, tol_2 = style_columns(t.tolerance)
    if len(t.style) != len(t.tolerance):
        raise ValueError(f"style {t.style!r} and tolerance {t.tolerance!r} differ in length")
    return dict(
        index=int(t.index),
        task=t.task,
        target_style_1=v.number(style_1, "style[0]", optional=False),
        target_style_2=v.number(style_2, "style[1]"),
        tolerance_1=v.number(tol_1, "tolerance[0]", optional=False, positive=True),
        tolerance_2=v.number(tol_2, "tolerance[1]", positive=True),
        attempt_limit=v.integer(t.limit, "attempt_limit", minimum=1, optional=True),
        preview_allowed=v.flag(t.preview_allowed, "preview_allowed"),
    )


def add_targets(
    engine: Engine, block_id: int, targets: Sequence[NewTarget], *, now: dt.datetime
) -> list[int]:
    """Create a block's targets (one transaction); returns their ids in the order given.

    Idempotent on (block, index): a target that exists is kept as it is. Styles and tolerances are
    in the task's units (driving km/h & ft, robot cm); `limit` counts real attempts.
    """
    rows = [_target_values(t) for t in targets]
    indices = [r["index"] for r in rows]
    if len(set(indices)) != len(indices):
        raise ValueError(f"target indices repeat: {indices}")
    now = v.moment(now)

    def write(s: OrmSession) -> list[int]:
        if s.get(Block, v.integer(block_id, "block_id")) is None:
            raise UnknownBlock(f"unknown block id {block_id}")
        existing = dict(s.execute(
            select(Target.index, Target.id).where(Target.block_id == block_id, Target.index.in_(indices))
        ).all())
        new = [Target(block_id=block_id, created_at=now, **r) for r in rows if r["index"] not in existing]
        s.add_all(new)
        s.flush()
        existing.update({t.index: t.id for t in new})
        return [existing[i] for i in indices]

    return run_write(engine, write)


def add_target(engine: Engine, block_id: int, target: NewTarget, *, now: dt.datetime) -> int:
    """One target of a block (see `add_targets`); returns its id."""
    return add_targets(engine, block_id, [target], now=now)[0]


def finish_target(engine: Engine, target_id: int, status: str, *, now: dt.datetime) -> None:
    """Close a target as "succeeded" or "exhausted" at `now` (repeating the same status is a no-op).

    The engine does not decide this: `record_attempt` closes a target by the target-ending rule in
    the attempt's own transaction, and `settle_target` heals one whose end was not recorded.
    """
    v.one_of(status, TARGET_END_STATUSES, "target status")
    now = v.moment(now)

    def write(s: OrmSession) -> None:
        target = _open_target(s, target_id, allow_status=status)
        if target.status != status:
            target.status = status
            target.finished_at = now

    run_write(engine, write)


def settle_target(engine: Engine, target_id: int, *, now: dt.datetime) -> str:
    """Apply the target-ending rule (`db.values.target_end_status`) to an open target's recorded
    attempts, closing it if its end condition is met; returns its status after the write."""
    now = v.moment(now)

    def write(s: OrmSession) -> str:
        target = s.get(Target, v.integer(target_id, "target_id"), with_for_update=True)
        if target is None:
            raise UnknownTarget(f"unknown target id {target_id}")
        if target.status != "open":
            return target.status
        any_success, real = s.execute(
            select(func.count().filter(AttemptRow.success.is_(True)),
                   func.count().filter(AttemptRow.is_real.is_(True)))
            .where(AttemptRow.target_id == target.id)
        ).one()
        status = target_end_status(None, real, target.attempt_limit, any_success=bool(any_success))
        if status != "open":
            target.status, target.finished_at = status, now
        return status

    return run_write(engine, write)


def _open_target(s: OrmSession, target_id: int, allow_status: str = "open") -> Target:
    """The target row, locked for update; ValueError if unknown or finished otherwise."""
    target = s.get(Target, v.integer(target_id, "target_id"), with_for_update=True)
    if target is None:
        raise UnknownTarget(f"unknown target id {target_id}")
    if target.status not in ("open", allow_status):
        raise TargetFinished(target_id, target.status)
    return target


def _state_of(engine: Engine, column: Any, row_id: Any) -> Any:
    """The state (`load_session_state`) of the session owning the block or target whose id
    `column` holds `row_id`, or None when there is no such row (or the session is gone)."""
    if not isinstance(row_id, int) or isinstance(row_id, bool):
        return None
    owner = (select(Block.session_id).where(Block.id == row_id) if column is Block.id else
             select(Block.session_id).join(Target, Target.block_id == Block.id).where(Target.id == row_id))
    with session_scope(engine, read_only=True) as s:
        session_id = s.scalar(owner)
    if session_id is None:
        return None
    try:
        return load_session_state(engine, session_id)
    except SessionGone:  # deleted between the two reads
        return None


def get_target(engine: Engine, target_id: int) -> Optional[TargetState]:
    """A target with its attempts, or None (the value `load_session_state` holds for it)."""
    state = _state_of(engine, Target.id, target_id)
    return None if state is None else state.target(target_id)


def list_blocks(engine: Engine, session_id: int) -> list[BlockState]:
    """A session's blocks in the order they were started, with their targets ([] if none)."""
    try:
        return list(load_session_state(engine, session_id).blocks)
    except SessionGone:
        return []


def list_targets(engine: Engine, block_id: int) -> list[TargetState]:
    """A block's targets by index, with their attempts ([] for an unknown block)."""
    state = _state_of(engine, Block.id, block_id)
    block = None if state is None else next((b for b in state.blocks if b.id == block_id), None)
    return [] if block is None else list(block.targets)


def list_attempts(engine: Engine, target_id: int) -> list[Attempt]:
    """A target's attempts by number, with their outcomes ([] for an unknown target)."""
    target = get_target(engine, target_id)
    return [] if target is None else list(target.attempts)


def _attempt_value(row: AttemptRow) -> Attempt:
    """An attempt row (outcomes loaded) as the `Attempt` value."""
    outcomes = tuple(
        Outcome(task=o.task, style=style_tuple(o.achieved_style_1, o.achieved_style_2),
                error=o.style_error, within=bool(o.within_tolerance), task_error=o.task_error)
        for o in sorted(row.outcomes, key=lambda o: o.id)
    )
    return Attempt(
        id=row.id, target_id=row.target_id, number=row.number, kind=row.kind,
        is_real=bool(row.is_real), task=row.task, latent=(row.latent_1, row.latent_2),
        query=(row.query_a, row.query_b), choice=row.choice, outcomes=outcomes,
        success=row.success, style_error=row.style_error, task_error=row.task_error,
        shown_at=row.shown_at, acted_at=row.acted_at, decision_time_ms=row.decision_time_ms,
        browser_shown_ms=row.browser_shown_ms, browser_acted_ms=row.browser_acted_ms,
        decision_time_source=row.decision_time_source, action_key=row.action_key, details=row.details,
    )


def _outcome(item: Outcome) -> Outcome:
    if not isinstance(item, Outcome):
        raise ValueError(f"outcomes must be db.values.Outcome values, got {type(item).__name__}")
    v.identifier(item.task, "outcome task")
    style = tuple(item.style)
    style_columns(style)  # 1 or 2 values
    return Outcome(
        task=item.task,
        style=tuple(v.number(x, f"outcome style[{i}]", optional=False) for i, x in enumerate(style)),
        error=v.number(item.error, "outcome error", optional=False),
        within=v.flag(item.within, "outcome within"),
        task_error=v.number(item.task_error, "outcome task_error"),
    )


def _latent(value: Any) -> tuple[Optional[float], Optional[float]]:
    values = tuple(value) if isinstance(value, (tuple, list)) else None
    if values is None or len(values) > 2:
        raise ValueError(f"latent must be a tuple of at most two numbers, got {value!r}")
    values = values + (None,) * (2 - len(values))
    return v.number(values[0], "latent[0]"), v.number(values[1], "latent[1]")


def _pair(value: Any, what: str) -> tuple[Any, Any]:
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ValueError(f"{what} must be a pair (first, second), got {value!r}")
    return value[0], value[1]


def _checked_attempt(a: Attempt, now: dt.datetime) -> dict[str, Any]:
    """An Attempt checked and laid out as the attempt row's columns (ValueError on bad input).

    Decision time: given (source "given"), else the browser's `browser_acted_ms` −
    `browser_shown_ms` when both are set (source "browser"), else `now` − `shown_at` in ms, never
    negative (source "server").
    """
    if not isinstance(a, Attempt):
        raise ValueError(f"attempt must be a db.values.Attempt, got {type(a).__name__}")
    v.one_of(a.kind, ATTEMPT_KINDS, "attempt kind")
    v.flag(a.is_real, "is_real")
    if a.task is not None:
        v.identifier(a.task, "task")
    lat_1, lat_2 = _latent(a.latent)
    q_a, q_b = _pair(a.query, "query")
    q_a = v.integer(q_a, "query[0]", minimum=0, optional=True)
    q_b = v.integer(q_b, "query[1]", minimum=0, optional=True)
    choice = v.integer(a.choice, "choice", minimum=0, optional=True)
    if choice is not None and choice > 1:
        raise ValueError(f"choice must be 0 (first preferred) or 1 (second), got {choice}")
    if a.kind == "query" and (q_a is None or q_b is None or choice is None):
        raise ValueError("a query attempt needs both query indices and the choice")
    if a.kind != "query" and lat_1 is None:
        raise ValueError(f"a {a.kind} attempt needs the latent point (latent[0] at least)")
    outs = [_outcome(o) for o in a.outcomes]
    tasks = [o.task for o in outs]
    if len(set(tasks)) != len(tasks):
        raise ValueError(f"outcomes repeat a task: {tasks}")
    if a.shown_at is not None and not isinstance(a.shown_at, dt.datetime):
        raise ValueError(f"shown_at must be a datetime (UTC), got {a.shown_at!r}")
    key = a.action_key
    if key is not None and (not isinstance(key, str) or not 0 < len(key) <= 128):
        raise ValueError("action_key must be a string of 1-128 characters")
    if a.details is not None:
        v.json_value(a.details, "details")
    decision = v.number(a.decision_time_ms, "decision_time_ms")
    shown = as_utc(a.shown_at)
    b_shown = v.number(a.browser_shown_ms, "browser_shown_ms")
    b_acted = v.number(a.browser_acted_ms, "browser_acted_ms")
    if b_shown is not None and b_acted is not None and b_acted < b_shown:
        raise ValueError(f"browser_acted_ms ({b_acted}) is before browser_shown_ms ({b_shown})")
    source = "given" if decision is not None else None
    if decision is None and b_shown is not None and b_acted is not None:
        decision, source = b_acted - b_shown, "browser"
    elif decision is None and shown is not None:
        decision, source = max(0.0, (now - shown).total_seconds() * 1000.0), "server"
    return dict(
        kind=a.kind, is_real=bool(a.is_real), task=a.task, latent_1=lat_1, latent_2=lat_2,
        query_a=q_a, query_b=q_b, choice=choice,
        style_error=v.number(a.style_error, "style_error"),
        task_error=v.number(a.task_error, "task_error"),
        success=v.flag(a.success, "success", optional=True),
        shown_at=shown, acted_at=now, decision_time_ms=decision, browser_shown_ms=b_shown,
        browser_acted_ms=b_acted, decision_time_source=source, action_key=key, details=a.details,
        outcomes=[
            dict(task=o.task, achieved_style_1=style_columns(o.style)[0],
                 achieved_style_2=style_columns(o.style)[1], style_error=o.error,
                 task_error=o.task_error, within_tolerance=o.within)
            for o in outs
        ],
    )
_INSERT_ATTEMPT = insert(AttemptRow.__table__).returning(AttemptRow.__table__.c.id)
_INSERT_OUTCOMES = insert(AttemptOutcome.__table__)


def _recorded_value(attempt_id: int, target_id: int, number: int, row: Mapping[str, Any]) -> Attempt:
    """The `Attempt` value of a row just inserted from `row` (the `_checked_attempt` columns)."""
    return Attempt(
        id=attempt_id, target_id=target_id, number=number, kind=row["kind"], is_real=row["is_real"],
        task=row["task"], latent=(row["latent_1"], row["latent_2"]), query=(row["query_a"], row["query_b"]),
        choice=row["choice"],
        outcomes=tuple(Outcome(task=o["task"], style=style_tuple(o["achieved_style_1"], o["achieved_style_2"]),
                               error=o["style_error"], within=bool(o["within_tolerance"]), task_error=o["task_error"])
                       for o in row["outcomes"]),
        success=row["success"], style_error=row["style_error"], task_error=row["task_error"],
        shown_at=row["shown_at"], acted_at=row["acted_at"], decision_time_ms=row["decision_time_ms"],
        browser_shown_ms=row["browser_shown_ms"], browser_acted_ms=row["browser_acted_ms"],
        decision_time_source=row["decision_time_source"], action_key=row["action_key"], details=row["details"],
    )


def _recorded_by_key(s: OrmSession, action_key: str) -> Optional[Recorded]:
    """The duplicate rule: the attempt recorded with `action_key` (with its target's status and
    real-attempt count), or None (one indexed lookup; the full read only for a repeated key)."""
    if s.scalar(select(AttemptRow.id).where(AttemptRow.action_key == action_key)) is None:
        return None
    earlier = s.scalar(
        select(AttemptRow).options(selectinload(AttemptRow.outcomes))
        .where(AttemptRow.action_key == action_key)
    )
    if earlier is None:
        return None
    status, real = s.execute(
        select(Target.status, func.count(AttemptRow.id).filter(AttemptRow.is_real.is_(True)))
        .outerjoin(AttemptRow, AttemptRow.target_id == Target.id)
        .where(Target.id == earlier.target_id).group_by(Target.id)
    ).one()
    return Recorded(attempt=_attempt_value(earlier), duplicate=True, target_status=status,
                    real_attempts=int(real))


def find_attempt(engine: Engine, action_key: str) -> Optional[Recorded]:
    """The attempt already recorded with `action_key` (`duplicate=True`), or None: callers check
    this before acting so that a repeated action key does not act twice."""
    if not isinstance(action_key, str) or not action_key:
        return None
    with session_scope(engine, read_only=True) as s:
        return _recorded_by_key(s, action_key)


def record_attempt(engine: Engine, target_id: int, attempt: Attempt, *, now: dt.datetime) -> Recorded:
    """Record one attempt on an open target at `now`, numbered 1, 2, ... within the target, and
    close the target in the same transaction when the target-ending rule says so.

    `kind` is click | slider | preview (need `latent[0]`) or query (needs both `query` indices
    and `choice` 0/1). Real attempts beyond the target's `attempt_limit` are refused. The
    duplicate rule: with an `action_key` recorded before, the earlier attempt is returned
    unchanged (`duplicate=True`; the key must belong to the same target).
    """
    now = v.moment(now)
    values = _checked_attempt(attempt, now)
    action_key = values["action_key"]

    def write(s: OrmSession) -> Recorded:
        if action_key is not None:
            earlier = _recorded_by_key(s, action_key)
            if earlier is not None:
                if earlier.attempt.target_id != target_id:
                    raise ActionKeyReused(action_key, earlier.attempt.target_id)
                return earlier
        target = _open_target(s, target_id)
        last, real = s.execute(
            select(func.max(AttemptRow.number), func.count().filter(AttemptRow.is_real.is_(True)))
            .where(AttemptRow.target_id == target.id)
        ).one()
        if values["is_real"] and target.attempt_limit is not None and real >= target.attempt_limit:
            raise AttemptLimitReached(target_id, target.attempt_limit)
        number = (last or 0) + 1
        columns = {k: v for k, v in values.items() if k != "outcomes"}
        attempt_id = s.execute(_INSERT_ATTEMPT, {"target_id": target.id, "number": number, **columns}).scalar_one()
        if values["outcomes"]:
            s.execute(_INSERT_OUTCOMES, [{"attempt_id": attempt_id, **o} for o in values["outcomes"]])
        real += int(values["is_real"])
        status = target_end_status(values["success"], real, target.attempt_limit)
        if status != "open":
            target.status, target.finished_at = status, now
        return Recorded(attempt=_recorded_value(attempt_id, target.id, number, values), duplicate=False,
                        target_status=status, real_attempts=real)

    return run_write(engine, write)
