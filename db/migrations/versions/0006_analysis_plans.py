"""Registered analysis plans (issue 34 item 5): `analysis_plans` and `plan_amendments`.

`analysis_plans`: one row per study, the plan `pecan-study plan` wrote (Markdown and its
SHA-256, the protocol's hash), frozen (`frozen_at`) when the first participant enrolls.
`plan_amendments`: dated, reasoned changes of a frozen plan or protocol. Additive: no existing
table changes.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-24 22:20:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op


revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Apply this revision."""
    op.create_table(
        "analysis_plans",
        sa.Column("study_id", sa.String(length=64), nullable=False),
        sa.Column("plan", sa.JSON(), nullable=False),
        sa.Column("protocol", sa.JSON(), nullable=False),
        sa.Column("markdown", sa.Text(), nullable=False),
        sa.Column("plan_hash", sa.String(length=64), nullable=False),
        sa.Column("protocol_hash", sa.String(length=64), nullable=False),
        sa.Column("registered_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("frozen_at", sa.DateTime(timezone=True), nullable=True),
        sa.ForeignKeyConstraint(["study_id"], ["studies.id"],
                                name=op.f("fk_analysis_plans_study_id_studies"), ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("study_id", name=op.f("pk_analysis_plans")),
    )
    op.create_table(
        "plan_amendments",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("study_id", sa.String(length=64), nullable=False),
        sa.Column("amended_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("reason", sa.Text(), nullable=False),
        sa.Column("changes", sa.JSON(), nullable=False),
        sa.Column("old_plan_hash", sa.String(length=64), nullable=False),
        sa.Column("new_plan_hash", sa.String(length=64), nullable=False),
        sa.Column("old_protocol_hash", sa.String(length=64), nullable=False),
        sa.Column("new_protocol_hash", sa.String(length=64), nullable=False),
        sa.ForeignKeyConstraint(["study_id"], ["studies.id"],
                                name=op.f("fk_plan_amendments_study_id_studies"), ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_plan_amendments")),
    )
    op.create_index(op.f("ix_plan_amendments_study_id"), "plan_amendments", ["study_id"])


def downgrade() -> None:
    """Revert this revision."""
    op.drop_index(op.f("ix_plan_amendments_study_id"), table_name="plan_amendments")
    op.drop_table("plan_amendments")
    op.drop_table("analysis_plans")
