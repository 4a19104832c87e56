"""Deployment settings kept with the data (issue 33): the `settings` table.

One row per setting (`name`, `value`). The first is `token_key_fingerprint`: HMAC-SHA256 of the
link-token key under a fixed label (`db.tokens.fingerprint`), so every process can tell whether
its key is the one the database's links were issued under, and refuse to serve with another.
Additive: no existing table changes.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-24 21:30:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Apply this revision."""
    op.create_table(
        "settings",
        sa.Column("name", sa.String(length=64), nullable=False),
        sa.Column("value", sa.Text(), nullable=False),
        sa.PrimaryKeyConstraint("name", name=op.f("pk_settings")),
    )


def downgrade() -> None:
    """Revert this revision."""
    op.drop_table("settings")
