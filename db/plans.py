"""Registered analysis plans in the database: `analysis_plans` and `plan_amendments`.

The study layer (`study.plan`) writes the plan's Markdown and hashes; this module only stores
them. A plan is replaced freely until the first participant enrolls (`frozen_at`, set by
`db.enrollment.register_participant`); after that only `amend_plan` changes it, with a dated,
reasoned `plan_amendments` row. Every write is one short transaction.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from typing import Any, Optional

from sqlalchemy import Engine, func, select

from db import validation as v
from db.errors import PlanFrozen  # noqa: F401 (raised here; its home is db.errors)
from db.models import PlanAmendment, RegisteredPlan, Session, Study, as_utc
from db.session import run_write, session_scope


@dataclass(frozen=True)
class StoredPlan:
    """A study's registered plan as stored (`frozen_at` None: no participant enrolled yet)."""

    study_id: str
    plan: dict[str, Any]
    protocol: dict[str, Any]
    markdown: str
    plan_hash: str
    protocol_hash: str
    registered_at: dt.datetime
    frozen_at: Optional[dt.datetime]
    amendments: int


def stored_plan(engine: Engine, study_id: str) -> Optional[StoredPlan]:
    """The registered plan of `study_id`, or None."""
    with session_scope(engine, read_only=True) as s:
        row = s.get(RegisteredPlan, study_id)
        if row is None:
            return None
        n = len(s.scalars(select(PlanAmendment.id).where(PlanAmendment.study_id == study_id)).all())
        return StoredPlan(row.study_id, dict(row.plan), dict(row.protocol), row.markdown,
                          row.plan_hash, row.protocol_hash, as_utc(row.registered_at),
                          as_utc(row.frozen_at), n)


def save_plan(engine: Engine, study_id: str, plan: dict[str, Any], protocol: dict[str, Any],
              markdown: str, plan_hash: str, protocol_hash: str, *, now: dt.datetime) -> None:
    """Register (or, before the first enrollment, replace) the plan of an existing study.
    `PlanFrozen` once a participant has enrolled and the hashes differ. A plan first registered
    when the study already has sessions is frozen at once."""
    v.identifier(study_id, "study id")
    now = v.moment(now)

    def write(s) -> None:  # noqa: ANN001
        if s.get(Study, study_id) is None:
            raise ValueError(f"unknown study {study_id!r}")
        row = s.get(RegisteredPlan, study_id, with_for_update=True)
        if row is None:
            # registered after participants enrolled: frozen at once (the report lists it)
            enrolled = s.scalar(select(func.count()).where(Session.study_id == study_id))
            s.add(RegisteredPlan(study_id=study_id, plan=plan, protocol=protocol, markdown=markdown,
                                 plan_hash=plan_hash, protocol_hash=protocol_hash,
                                 registered_at=now, frozen_at=now if enrolled else None))
            return
        if (row.plan_hash, row.protocol_hash) == (plan_hash, protocol_hash):
            return
        if row.frozen_at is not None:
            raise PlanFrozen(f"the analysis plan of {study_id!r} was frozen at "
                             f"{as_utc(row.frozen_at):%Y-%m-%d %H:%M} UTC (first enrollment)")
        row.plan, row.protocol, row.markdown = plan, protocol, markdown
        row.plan_hash, row.protocol_hash = plan_hash, protocol_hash
        row.registered_at = now

    run_write(engine, write)


def amend_plan(engine: Engine, study_id: str, plan: dict[str, Any], protocol: dict[str, Any],
               markdown: str, plan_hash: str, protocol_hash: str, reason: str,
               changes: list[str], *, now: dt.datetime) -> None:
    """Record a dated amendment of a frozen plan (ValueError if there is no frozen plan, the
    reason is empty or nothing changed) and make the amended version current."""
    if not isinstance(reason, str) or not reason.strip():
        raise ValueError("an amendment needs a reason (--amend REASON)")
    now = v.moment(now)

    def write(s) -> None:  # noqa: ANN001
        row = s.get(RegisteredPlan, study_id, with_for_update=True)
        if row is None or row.frozen_at is None:
            raise ValueError(f"the plan of {study_id!r} is not frozen (no participant enrolled): "
                             "register the change without --amend")
        if (row.plan_hash, row.protocol_hash) == (plan_hash, protocol_hash):
            raise ValueError(f"the protocol of {study_id!r} has not changed: nothing to amend")
        s.add(PlanAmendment(study_id=study_id, amended_at=now, reason=reason.strip(),
                            changes=list(changes), old_plan_hash=row.plan_hash,
                            new_plan_hash=plan_hash, old_protocol_hash=row.protocol_hash,
                            new_protocol_hash=protocol_hash))
        row.plan, row.protocol, row.markdown = plan, protocol, markdown
        row.plan_hash, row.protocol_hash = plan_hash, protocol_hash

    run_write(engine, write)
