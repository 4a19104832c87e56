"""Participant-link tokens stored as keyed hashes: every clear `sessions.token` is replaced by its
HMAC-SHA256 under the database's token key (`db.tokens`), so the file holds no usable link.

Existing links keep working: a presented token is hashed before the lookup. The schema does not
change (a 64-character hex digest fits `String(128)`).

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-15 19:30:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

from db.tokens import hash_with, resolve_key

revision: str = '0004'
down_revision: str | None = '0003'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Hash every clear token in place (run once, inside the migration's transaction)."""
    bind = op.get_bind()
    rows = bind.execute(sa.text("SELECT id, token FROM sessions WHERE token IS NOT NULL")).all()
    if not rows:
        return  # a new database needs no key yet (PostgreSQL: none may be configured at `db init`)
    key = resolve_key(bind.engine.url)  # the fingerprint table comes in 0005
    for sid, token in rows:
        bind.execute(sa.text("UPDATE sessions SET token = :t WHERE id = :i"), {"t": hash_with(key, token), "i": sid})


def downgrade() -> None:
    """A hash cannot be turned back into a token: the stored hashes stay, and links issued before
    the downgrade stop working with the older code (re-register or issue new links)."""
