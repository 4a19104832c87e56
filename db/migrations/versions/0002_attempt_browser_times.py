"""Attempts keep the browser's own times beside the server's: browser_shown_ms (stimulus first
painted) and browser_acted_ms (the press), both on the browser's performance clock in Unix epoch
ms, and decision_time_source ("browser", "server" or "given"). Earlier rows keep NULLs: their
decision times came from the server.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-15 19:30:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Apply this revision."""
    with op.batch_alter_table("attempts") as batch:
        batch.add_column(sa.Column("browser_shown_ms", sa.Float(), nullable=True))
        batch.add_column(sa.Column("browser_acted_ms", sa.Float(), nullable=True))
        batch.add_column(sa.Column("decision_time_source", sa.String(length=16), nullable=True))


def downgrade() -> None:
    """Revert this revision."""
    with op.batch_alter_table("attempts") as batch:
        batch.drop_column("decision_time_source")
        batch.drop_column("browser_acted_ms")
        batch.drop_column("browser_shown_ms")
