"""A database from a future schema version (issue 19 D8): every command refuses it with one line
naming the revision, and nothing reads or changes it (no 40-line alembic traceback, no silent read)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
from alembic import command
from sqlalchemy import text

from db import enrollment
from db.models import utcnow
from db.export import read_tables
from db.session import (
    NewerSchemaError,
    alembic_config,
    check_revision_known,
    current_revision,
    head_revision,
    init_db,
    known_revisions,
    make_engine,
    open_existing,
    schema_problems,
)

FUTURE = "0099_from_the_future"
MESSAGE = f"this database was made by a newer version (revision {FUTURE})"

COMMANDS = [
    ["db", "init", "--url", "{url}"],
    ["db", "info", "--url", "{url}"],
    ["db", "export", "--out", "{tmp}/export", "--url", "{url}"],
    ["db", "add-attempt", "1", "--kind", "click", "--latent", "0.1", "--url", "{url}"],
    ["participants", "add", "P02", "--study", "robot", "--url", "{url}"],
    ["participants", "list", "--url", "{url}"],
    ["participants", "withdraw", "P01", "--url", "{url}"],
    ["participants", "delete", "P01", "--yes", "--url", "{url}"],
    ["participants", "answers", "P01", "easy_pos_1=3", "--study", "robot", "--method", "pecan", "--url", "{url}"],
    ["report", "--url", "{url}", "--out", "{tmp}/report"],
    ["pilot", "--protocol", "robot", "--participants", "1", "--url", "{url}", "--allow-live", "--no-report"],
]


@pytest.fixture()
def future_db(tmp_path: Path) -> dict[str, str]:
    path = tmp_path / "future.sqlite"
    url = f"sqlite:///{path}"
    engine = init_db(url)
    enrollment.ensure_study(engine, "robot", "Study 1", ["pecan", "segma"], now=utcnow())
    enrollment.register_participant(engine, "P01", "robot", now=utcnow())
    with engine.begin() as conn:  # what a newer release's migration would leave behind
        conn.execute(text("UPDATE alembic_version SET version_num = :v"), {"v": FUTURE})
    engine.dispose()
    return {"url": url, "tmp": str(tmp_path), "path": str(path)}


def _digest(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.mark.parametrize("args", COMMANDS, ids=[" ".join(c[:2]) for c in COMMANDS])
def test_every_command_refuses_a_newer_database(run, one_line_error, future_db, args, monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path / "models"))
    before = _digest(future_db["path"])
    one_line_error(run(*[a.format(**future_db) for a in args]), MESSAGE)
    assert _digest(future_db["path"]) == before
    assert not (tmp_path / "export").exists() and not (tmp_path / "report").exists()


def test_python_api_refuses_it_too(future_db) -> None:
    for call in (init_db, open_existing, read_tables):
        with pytest.raises(NewerSchemaError, match=rf"revision {FUTURE}"):
            call(future_db["url"])


# every schema revision a release has shipped, oldest first: a database made by any of them must
# open (a revision dropped from db/migrations, or a check that took an older one for a newer one,
# would lock a study out of its own data). A new migration adds its id here.
RELEASED = ("0001", "0002", "0003", "0004", "0005", "0006")


def test_every_released_revision_is_still_shipped() -> None:
    assert set(RELEASED) <= known_revisions(), f"dropped: {sorted(set(RELEASED) - known_revisions())}"
    assert RELEASED[-1] == head_revision(), "a new migration: add its id to RELEASED"


@pytest.mark.parametrize("rev", RELEASED[:-1])
def test_known_older_revisions_still_open(tmp_path: Path, rev: str) -> None:
    """A database left at an older revision opens as it is (not refused as newer, not migrated
    behind the user's back), and `db init` (`init_db`) migrates it to the latest schema."""
    url = f"sqlite:///{tmp_path / f'at-{rev}.sqlite'}"
    engine = make_engine(url)
    try:
        command.upgrade(alembic_config(engine), rev)  # the database as that release left it
    finally:
        engine.dispose()
    opened = open_existing(url)
    try:
        assert current_revision(opened) == rev
        assert check_revision_known(opened) == rev
    finally:
        opened.dispose()
    migrated = init_db(url)
    try:
        assert current_revision(migrated) == head_revision() and schema_problems(migrated) == []
    finally:
        migrated.dispose()
