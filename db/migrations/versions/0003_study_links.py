"""Anonymous study links (issue 17): the `study_links` table.

One row per study with an anonymous link `?study=<id>&join=<key>` (online panels): the key,
whether the link is open, when it was made and last changed, how many joined through it.
Additive: no existing table changes. A session's new status `declined` needs no schema change.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-15 19:40:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Apply this revision."""
    op.create_table(
        "study_links",
        sa.Column("study_id", sa.String(length=64), nullable=False),
        sa.Column("join_key", sa.String(length=64), nullable=False),
        sa.Column("open", sa.Boolean(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("changed_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("joined", sa.Integer(), nullable=False),
        sa.ForeignKeyConstraint(["study_id"], ["studies.id"], name=op.f("fk_study_links_study_id_studies"),
                                ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("study_id", name=op.f("pk_study_links")),
        sa.UniqueConstraint("join_key", name=op.f("uq_study_links_join_key")),
    )


def downgrade() -> None:
    """Revert this revision."""
    op.drop_table("study_links")
