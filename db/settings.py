"""Deployment settings kept with the data (the `settings` table, `db.models.Setting`): short
name -> text rows shared by every server of one database, e.g. the console's logged-out cookies
(`study.app.console_session`). The token key's fingerprint is `db.tokens`'s own row."""

from __future__ import annotations

from collections.abc import Callable

from sqlalchemy import Engine, delete, select
from sqlalchemy.orm import Session as OrmSession

from db.models import Setting
from db.session import run_write, session_scope


def add_pruning(engine: Engine, name: str, value: str, *, prefix: str, keep: Callable[[str], bool]) -> None:
    """In one transaction: delete the rows named `prefix...` whose value `keep` rejects, then add
    `name` = `value` unless a row of that name is already there (its value then stays)."""
    if not name.startswith(prefix) or len(name) > 64:
        raise ValueError(f"setting name must start with {prefix!r} and have at most 64 characters, got {name!r}")

    def write(s: OrmSession) -> None:
        rows = s.execute(select(Setting.name, Setting.value).where(Setting.name.startswith(prefix))).all()
        gone = [n for n, v in rows if not keep(v)]
        if gone:
            s.execute(delete(Setting).where(Setting.name.in_(gone)))
        if name not in {n for n, _ in rows}:
            s.add(Setting(name=name, value=value))

    run_write(engine, write)


def has_setting(engine: Engine, name: str) -> bool:
    """Whether a settings row named `name` exists."""
    with session_scope(engine, read_only=True) as s:
        return s.scalar(select(Setting.name).where(Setting.name == name)) is not None
