"""`db.plans` and the freeze at the first enrollment (issue 34 item 5); an older database
without the plan tables still reads."""

from __future__ import annotations

import datetime as dt

import pytest
from alembic import command

from db import plans
from db import enrollment
from db.export import read_tables
from db.session import alembic_config, init_db, make_engine

NOW = dt.datetime(2026, 12, 24, 12, 0, tzinfo=dt.timezone.utc)


@pytest.fixture
def engine(tmp_path):
    eng = init_db(f"sqlite:///{tmp_path / 'db.sqlite'}")
    enrollment.ensure_study(eng, "followup", "Follow-up", ["pecan", "aprel"], now=NOW)
    yield eng
    eng.dispose()


def test_first_enrollment_freezes_and_only_an_amendment_changes_it(engine) -> None:
    plans.save_plan(engine, "followup", {"alpha": 0.05}, {"id": "followup"}, "# p\n", "a" * 64,
                    "b" * 64, now=NOW)
    plans.save_plan(engine, "followup", {"alpha": 0.01}, {"id": "followup"}, "# q\n", "c" * 64,
                    "b" * 64, now=NOW)  # before enrollment: replaced
    assert plans.stored_plan(engine, "followup").plan == {"alpha": 0.01}
    with pytest.raises(ValueError, match="not frozen"):
        plans.amend_plan(engine, "followup", {}, {}, "", "d" * 64, "e" * 64, "why", [], now=NOW)
    enrollment.register_participant(engine, "P01", "followup", now=NOW + dt.timedelta(hours=1))
    enrollment.register_participant(engine, "P02", "followup", now=NOW + dt.timedelta(hours=2))
    stored = plans.stored_plan(engine, "followup")
    assert stored.frozen_at == NOW + dt.timedelta(hours=1)  # the first enrollment, not the last
    with pytest.raises(plans.PlanFrozen, match="frozen at 2026-12-24 13:00 UTC"):
        plans.save_plan(engine, "followup", {}, {}, "# r\n", "d" * 64, "b" * 64, now=NOW)
    with pytest.raises(ValueError, match="needs a reason"):
        plans.amend_plan(engine, "followup", {}, {}, "", "d" * 64, "e" * 64, "  ", [], now=NOW)
    with pytest.raises(ValueError, match="has not changed"):
        plans.amend_plan(engine, "followup", {}, {}, "", "c" * 64, "b" * 64, "why", [], now=NOW)
    plans.amend_plan(engine, "followup", {"alpha": 0.02}, {"id": "followup"}, "# s\n", "d" * 64,
                     "e" * 64, "board asked", ["plan.alpha"], now=NOW + dt.timedelta(days=1))
    stored = plans.stored_plan(engine, "followup")
    assert (stored.plan_hash, stored.amendments, stored.frozen_at) == (
        "d" * 64, 1, NOW + dt.timedelta(hours=1))
    amendment = read_tables(engine)["plan_amendments"].iloc[0]
    assert amendment["reason"] == "board asked" and amendment["old_plan_hash"] == "c" * 64


def test_unknown_study_is_refused(engine) -> None:
    with pytest.raises(ValueError, match="unknown study 'robot'"):
        plans.save_plan(engine, "robot", {}, {}, "", "a" * 64, "b" * 64, now=NOW)


def test_database_before_migration_0006_still_reads(tmp_path) -> None:
    url = f"sqlite:///{tmp_path / 'old.sqlite'}"
    eng = make_engine(url)
    try:
        command.upgrade(alembic_config(eng), "0005")
        frames = read_tables(eng)
    finally:
        eng.dispose()
    assert frames["analysis_plans"].empty and "plan_hash" in frames["analysis_plans"]
    assert frames["plan_amendments"].empty


def test_plan_registered_after_enrollment_is_frozen_at_once(engine) -> None:
    enrollment.register_participant(engine, "P01", "followup", now=NOW)
    later = NOW + dt.timedelta(days=2)
    plans.save_plan(engine, "followup", {}, {}, "# p\n", "a" * 64, "b" * 64, now=later)
    assert plans.stored_plan(engine, "followup").frozen_at == later
