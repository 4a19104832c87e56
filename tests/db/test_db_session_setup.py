"""Engines, pragmas, migrations and URL handling."""

from __future__ import annotations

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect, text

from db.models import ALL_METADATA
from db.session import (
    current_revision,
    default_url,
    head_revision,
    init_db,
    make_engine,
    open_existing,
    parse_url,
    session_scope,
)


def test_default_url_reads_env(monkeypatch) -> None:
    monkeypatch.delenv("PECAN_STUDY_DB_URL", raising=False)
    assert default_url() == "sqlite:///data/study.sqlite"
    monkeypatch.setenv("PECAN_STUDY_DB_URL", "postgresql+psycopg://u@h/db")
    assert default_url() == "postgresql+psycopg://u@h/db"


def test_plain_postgresql_url_uses_psycopg() -> None:
    assert parse_url("postgresql://u@h:5/db").drivername == "postgresql+psycopg"
    with pytest.raises(ValueError, match="unsupported database 'mysql'"):
        parse_url("mysql://u@h/db")
    with pytest.raises(ValueError, match="malformed database URL"):
        parse_url("not a url")


def test_sqlite_pragmas(tmp_path) -> None:
    engine = make_engine(f"sqlite:///{tmp_path / 'p.sqlite'}")
    with engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
        assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() == 30000
        assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == 2  # FULL
    engine.dispose()


def test_migrations_match_the_models(engine) -> None:
    assert current_revision(engine) == head_revision()
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn, opts={"compare_type": True}),
                                list(ALL_METADATA))
    assert diff == []
    tables = {t.name for md in ALL_METADATA for t in md.sorted_tables}
    assert set(inspect(engine).get_table_names()) >= tables >= {"participants", "settings"}


def test_init_db_is_idempotent_and_works_from_any_cwd(db_url, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    init_db(db_url).dispose()
    engine = init_db(db_url)
    assert current_revision(engine) == head_revision()
    engine.dispose()


def test_session_scope_rolls_back_on_error(engine) -> None:
    with pytest.raises(RuntimeError):
        with session_scope(engine) as s:
            s.execute(text("INSERT INTO studies (id, title, conditions, protocol_version, created_at)"
                           " VALUES ('x', 'x', '[]', '1', CURRENT_TIMESTAMP)"))
            raise RuntimeError("boom")
    with session_scope(engine, read_only=True) as s:
        assert s.execute(text("SELECT count(*) FROM studies")).scalar() == 0


def test_unwritable_or_missing_sqlite_paths_are_named(tmp_path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    with pytest.raises(ValueError, match="cannot create the database folder"):
        init_db(f"sqlite:///{blocker / 'sub' / 'db.sqlite'}")
    with pytest.raises(ValueError, match="no database at"):
        open_existing(f"sqlite:///{tmp_path / 'missing.sqlite'}")
    assert not (tmp_path / "missing.sqlite").exists()


def test_open_existing_refuses_an_uninitialised_database(tmp_path) -> None:
    path = tmp_path / "empty.sqlite"
    make_engine(f"sqlite:///{path}").connect().close()
    with pytest.raises(ValueError, match="no study schema"):
        open_existing(f"sqlite:///{path}")


def test_downgrade_to_base_and_upgrade_again(engine) -> None:
    from alembic import command

    from db.session import alembic_config

    command.downgrade(alembic_config(engine), "base")
    assert current_revision(engine) is None
    assert "attempts" not in inspect(engine).get_table_names()
    command.upgrade(alembic_config(engine), "head")
    assert current_revision(engine) == head_revision()



def test_run_write_never_retries_bad_input(engine) -> None:
    from db.session import run_write

    calls = []

    def bad(s) -> None:
        calls.append(1)
        raise ValueError("bad input")

    with pytest.raises(ValueError, match="bad input"):
        run_write(engine, bad)
    assert calls == [1]


# only PostgreSQL: on SQLite the race cannot happen (BEGIN IMMEDIATE serialises writers)
@pytest.mark.parametrize(
    "db_url",
    [pytest.param("postgresql", marks=pytest.mark.postgres)],
    indirect=True,
)
def test_run_write_retries_a_unique_race(engine) -> None:
    """A write losing a unique race to a concurrent writer is re-run, and re-reads."""
    from db.models import Study
    from db.session import run_write

    calls = []

    def write(s) -> str:
        calls.append(1)
        if len(calls) == 1:  # a concurrent writer inserts the row first and commits
            with session_scope(engine) as other:
                other.add(Study(id="raced", title="theirs", conditions=["a", "b"]))
            s.add(Study(id="raced", title="mine", conditions=["a", "b"]))
        return s.get(Study, "raced").title

    assert run_write(engine, write) == "theirs" and len(calls) == 2


def test_unsynced_writes_and_the_pilot_sync_mode(tmp_path) -> None:
    """Issue 18: `run_write(synced=False)` commits with synchronous=NORMAL and restores the
    connection's mode; an engine made with synchronous="NORMAL" (the pilot's own file) keeps it;
    anything else is refused."""
    from db.session import _unsynced, run_write

    url = f"sqlite:///{tmp_path / 's.sqlite'}"
    engine = init_db(url)
    with _unsynced(engine) as conn:
        assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == 1  # NORMAL for this write
    run_write(engine, lambda s: s.execute(text("CREATE TABLE t (x INTEGER)")) and None)
    run_write(engine, lambda s: s.execute(text("INSERT INTO t VALUES (7)")) and None, synced=False)
    with engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == 2  # FULL again
    other = make_engine(url)
    with other.connect() as conn:
        assert conn.exec_driver_sql("SELECT x FROM t").scalar() == 7  # committed
    pilot = make_engine(url, synchronous="NORMAL")
    with pilot.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == 1
    with _unsynced(pilot) as conn:
        pass
    with pilot.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == 1  # restored to NORMAL, not FULL
    with pytest.raises(ValueError, match="synchronous must be one of"):
        make_engine(url, synchronous="OFF")
    for e in (engine, other, pilot):
        e.dispose()
