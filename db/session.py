"""Engines, transactions and schema set-up.

- `default_url()` — env `PECAN_STUDY_DB_URL`, else the SQLite file `data/study.sqlite` relative to
  the working directory.
- `make_engine(url)` — an engine; SQLite gets WAL, foreign keys ON, a 30 s busy timeout,
  `synchronous=FULL` (a commit survives a crash of the process and of the machine) and write
  transactions that start with `BEGIN IMMEDIATE` (the write lock is taken up front, so concurrent
  writers queue on the busy timeout instead of failing with "database is locked"). PostgreSQL gets
  a connect timeout (10 s) and a statement timeout (60 s), `pg_connect_args`.
- `session_scope(engine)` — one short transaction: commit on exit, rollback on error.
- `run_write(engine, fn)` — `fn(session)` in its own write transaction with a bounded retry on lock
  contention, serialization failures and unique-constraint races. `synced=False` (SQLite) commits
  that one transaction with `synchronous=NORMAL`: for data derived from what is already stored
  (the participant's current step), which a machine crash may lose and the next read recomputes.
- `init_db(url)` — Alembic upgrade to the latest revision; returns an engine. It refuses a
  SQLite file of another program (tables, no schema version) and, after migrating, a database
  missing a table or column of `db.models` or failing SQLite's `PRAGMA quick_check`
  (`SchemaError`); `open_existing` runs the same check on a database at the latest revision.
- `check_revision_known(engine, url)` — ValueError when the database was made by a newer version
  of this software (its Alembic revision is not one this code ships); `init_db` and
  `open_existing` call it, so every command refuses such a database before touching it.

A SQLite file is created with mode 0600 (owner read/write only, whatever the umask); SQLite
gives its `-wal` and `-shm` files the mode of the database file. `init_db` also tightens an
existing file (and its `-wal`/`-shm`) that group or others could read.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

from sqlalchemy import Connection, Engine, create_engine, event, inspect  # Engine: callers' type of a database handle
from sqlalchemy.engine import URL, make_url
from sqlalchemy.exc import ArgumentError, DBAPIError, IntegrityError, OperationalError
from sqlalchemy.orm import Session
from sqlalchemy.pool import StaticPool

from db.errors import NewerSchemaError, SchemaError  # noqa: F401 (raised here; their home is db.errors)

ENV_URL = "PECAN_STUDY_DB_URL"
DEFAULT_URL = "sqlite:///data/study.sqlite"
DB_FILE_MODE = 0o600  # study data: readable and writable by the owner only
BUSY_TIMEOUT_S = 30.0
MAX_WRITE_TRIES = 8
_BACKOFF_S = 0.02
# execution option marking a read-only transaction (SQLite then begins DEFERRED, not IMMEDIATE)
_READ_ONLY = "pecan_read_only"
# PostgreSQL SQLSTATEs worth retrying: serialization failure, deadlock, lock not available
_PG_RETRY_STATES = {"40001", "40P01", "55P03"}

# PostgreSQL: how long a connection attempt, and one statement, may take before it fails (seconds)
ENV_PG_CONNECT_TIMEOUT = "PECAN_STUDY_PG_CONNECT_TIMEOUT_S"
ENV_PG_STATEMENT_TIMEOUT = "PECAN_STUDY_PG_STATEMENT_TIMEOUT_S"
PG_CONNECT_TIMEOUT_S = 10
PG_STATEMENT_TIMEOUT_S = 60

T = TypeVar("T")


def default_url() -> str:
    """The database URL: env `PECAN_STUDY_DB_URL`, else `sqlite:///data/study.sqlite` (cwd-relative)."""
    return os.environ.get(ENV_URL) or DEFAULT_URL


def parse_url(url: str | URL) -> URL:
    """Parse a database URL; `postgresql://` means the psycopg 3 driver. ValueError if malformed."""
    try:
        parsed = make_url(url)
    except ArgumentError as exc:
        raise ValueError(f"malformed database URL {str(url)!r}: {exc}") from None
    if parsed.drivername in ("postgresql", "postgres"):
        parsed = parsed.set(drivername="postgresql+psycopg")
    if parsed.get_backend_name() not in ("sqlite", "postgresql"):
        raise ValueError(
            f"unsupported database {parsed.get_backend_name()!r} in URL; use sqlite:///PATH "
            "or postgresql+psycopg://USER@HOST:PORT/DB"
        )
    return parsed


def sqlite_path(url: str | URL) -> Path | None:
    """The file of a SQLite URL (None for PostgreSQL or an in-memory SQLite database)."""
    parsed = parse_url(url)
    if parsed.get_backend_name() != "sqlite" or parsed.database in (None, "", ":memory:"):
        return None
    return Path(parsed.database)


def check_sqlite_location(url: str | URL, create: bool) -> None:
    """Make sure a SQLite URL's file can be used; ValueError naming the path otherwise.

    With `create=True` the parent folder is created and must be writable; with `create=False`
    the file must already exist (a read must not leave an empty database behind).
    """
    path = sqlite_path(url)
    if path is None:
        return
    try:
        _check_sqlite_location(path, create)
    except OSError as exc:  # e.g. a path longer than the file system allows
        raise ValueError(
            f"cannot use the database path {_short(path)}: {exc.strerror or exc}"
        ) from None


def _short(path: Path, limit: int = 120) -> str:
    """`path` for a message, its middle elided when it is very long."""
    text = str(path)
    return text if len(text) <= limit else f"{text[:60]}...{text[-40:]} ({len(text)} characters)"


def _check_sqlite_location(path: Path, create: bool) -> None:
    if not create:
        if not path.is_file():
            raise ValueError(
                f"no database at {path}; create it with `pecan-study db init --url ...`"
            )
        return
    blocker = next((p for p in [path.parent, *path.parent.parents] if p.exists()), None)
    if blocker is not None and not blocker.is_dir():
        raise ValueError(f"cannot create the database folder {path.parent}: {blocker} is a file")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(
            f"cannot create the database folder {path.parent}: {exc.strerror or exc}"
        ) from None
    if path.exists() and not path.is_file():
        raise ValueError(f"database path {path} exists and is not a file")
    target = path if path.exists() else path.parent
    if not os.access(target, os.W_OK):
        raise ValueError(f"database path {path} is not writable")


SYNC_MODES = ("FULL", "NORMAL")


def make_engine(url: str | URL, *, synchronous: str = "FULL") -> Engine:
    """An engine for `url` (SQLite or PostgreSQL with psycopg 3), configured for short durable writes.

    `synchronous` (SQLite): "FULL", the default, syncs every commit to disk; "NORMAL" (WAL) syncs
    only at checkpoints, so a commit survives a crash of the process but the last ones may be
    lost in a crash of the machine. Only for data that can be made again: the pilot's own file of
    simulated participants (the same seed gives the same rows), never a study database."""
    if synchronous not in SYNC_MODES:
        raise ValueError(f"synchronous must be one of {SYNC_MODES}, got {synchronous!r}")
    parsed = parse_url(url)
    if parsed.get_backend_name() == "postgresql":
        return create_engine(parsed, pool_pre_ping=True, connect_args=pg_connect_args(parsed))
    in_memory = sqlite_path(parsed) is None
    kwargs: dict = {"connect_args": {"timeout": BUSY_TIMEOUT_S, "check_same_thread": False}}
    if in_memory:
        kwargs["poolclass"] = StaticPool
    engine = create_engine(parsed, **kwargs)
    _configure_sqlite(engine, wal=not in_memory, synchronous=synchronous)
    if not in_memory:
        path = sqlite_path(parsed)

        @event.listens_for(engine, "do_connect")
        def _create_private(*_args) -> None:  # noqa: ANN002
            create_private_file(path)

    return engine


def _seconds(env: str, default: int) -> int:
    raw = os.environ.get(env, "").strip()
    if not raw:
        return default
    try:
        value = int(raw)
    except ValueError:
        value = -1
    if value < 0:
        raise ValueError(f"{env} must be a whole number of seconds >= 0, got {raw!r}")
    return value


def pg_connect_args(url: URL) -> dict:
    """psycopg connection arguments: `connect_timeout` (s, `$PECAN_STUDY_PG_CONNECT_TIMEOUT_S`,
    default 10; 0 = none) so an unreachable server fails instead of hanging a page, and `statement_timeout`
    (`$PECAN_STUDY_PG_STATEMENT_TIMEOUT_S`, default 60 s; 0 = none) so a stuck statement or lock
    wait ends in an error the caller reports. A `connect_timeout` or `options` in the URL wins."""
    args: dict = {}
    connect_s = _seconds(ENV_PG_CONNECT_TIMEOUT, PG_CONNECT_TIMEOUT_S)
    if "connect_timeout" not in url.query and connect_s:
        args["connect_timeout"] = max(2, connect_s)  # libpq's minimum
    if "options" not in url.query:
        args["options"] = f"-c statement_timeout={_seconds(ENV_PG_STATEMENT_TIMEOUT, PG_STATEMENT_TIMEOUT_S) * 1000}"
    return args


def create_private_file(path: Path) -> None:
    """Create `path` empty with mode 0600 if it does not exist (an empty file is a valid, empty
    SQLite database); an existing file is left as it is. SQLite then creates the `-wal` and
    `-shm` files with the same mode."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, DB_FILE_MODE)
    except FileExistsError:
        return
    except OSError:
        return  # SQLite's own open then reports the problem
    os.close(fd)


def restrict_permissions(path: Path) -> None:
    """Remove group and other permissions from the database file and its -wal/-shm files that
    this user owns (files of another owner are left alone)."""
    for p in (path, Path(f"{path}-wal"), Path(f"{path}-shm")):
        try:
            st = p.stat()
            if st.st_mode & 0o077 and st.st_uid == os.getuid():
                os.chmod(p, st.st_mode & 0o700)
        except OSError:
            continue


def _configure_sqlite(engine: Engine, wal: bool, synchronous: str = "FULL") -> None:
    """Pragmas on every new connection; explicit BEGIN (IMMEDIATE for writes) on every transaction."""

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_conn, _record) -> None:  # noqa: ANN001
        # take transaction control away from the sqlite3 module: SQLAlchemy emits BEGIN below
        dbapi_conn.isolation_level = None
        cur = dbapi_conn.cursor()
        if wal:
            cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA foreign_keys=ON")
        cur.execute(f"PRAGMA busy_timeout={int(BUSY_TIMEOUT_S * 1000)}")
        cur.execute(f"PRAGMA synchronous={synchronous}")
        cur.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn) -> None:  # noqa: ANN001
        read_only = conn.get_execution_options().get(_READ_ONLY, False)
        conn.exec_driver_sql("BEGIN" if read_only else "BEGIN IMMEDIATE")


@contextlib.contextmanager
def session_scope(engine: Engine, *, read_only: bool = False) -> Iterator[Session]:
    """One short transaction: commit on exit, rollback on error.

    Objects stay readable after the block (`expire_on_commit=False`). `read_only=True` starts a
    deferred transaction on SQLite, so reads do not queue behind writers.
    """
    bind = engine.execution_options(**{_READ_ONLY: True}) if read_only else engine
    session = Session(bind=bind, expire_on_commit=False)
    try:
        yield session
        session.commit()
    except BaseException:
        session.rollback()
        raise
    finally:
        session.close()


def _is_transient(exc: DBAPIError) -> bool:
    """True for lock contention / serialization failures a retry can resolve."""
    orig = exc.orig
    if isinstance(exc, IntegrityError):
        # a concurrent insert won a unique race; re-running re-reads and decides
        return getattr(orig, "sqlstate", None) == "23505" or "unique" in str(orig).lower()
    if getattr(orig, "sqlstate", None) in _PG_RETRY_STATES:
        return True
    message = str(orig).lower()
    return isinstance(exc, OperationalError) and ("locked" in message or "busy" in message)


def failure_kind(exc: BaseException) -> str | None:
    """What a database failure means for the person whose action it stopped: "disk_full"
    (SQLite "database or disk is full", PostgreSQL SQLSTATE 53100, OSError ENOSPC),
    "database_unavailable" (any other OperationalError / InterfaceError, a lost connection,
    SQLSTATE classes 08 and 57), "bad_input" (DataError, SQLSTATE class 22, e.g. a NUL byte in
    PostgreSQL text), or None when `exc` (with its causes) is no database failure."""
    import errno

    from sqlalchemy.exc import DataError, InterfaceError

    chain, seen, e = [], set(), exc
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        chain.append(e)
        orig = getattr(e, "orig", None)
        if orig is not None:
            chain.append(orig)
        e = e.__cause__ or e.__context__

    def state(x: BaseException) -> str:
        return str(getattr(x, "sqlstate", None) or getattr(x, "pgcode", None) or "")

    for x in chain:
        text = str(x).lower()
        if (isinstance(x, OSError) and x.errno == errno.ENOSPC) or "database or disk is full" in text \
                or "no space left on device" in text or state(x) == "53100":
            return "disk_full"
    for x in chain:
        if isinstance(x, DataError) or state(x).startswith("22"):
            return "bad_input"
        if isinstance(x, (OperationalError, InterfaceError)) or state(x)[:2] in ("08", "57") \
                or (isinstance(x, DBAPIError) and x.connection_invalidated):
            return "database_unavailable"
    return None


@contextlib.contextmanager
def _unsynced(engine: Engine) -> Iterator[Engine | Connection]:
    """A connection whose commits are not synced to disk (SQLite `synchronous=NORMAL`, restored
    afterwards); other databases get the engine unchanged.

    In WAL mode a NORMAL commit survives a crash of the process but may be lost (rolled back as a
    whole) in a crash of the machine before the next synced commit, which syncs it too."""
    if engine.dialect.name != "sqlite":
        yield engine
        return
    with engine.connect() as conn:
        raw = conn.connection.driver_connection  # outside any transaction: PRAGMA applies now
        before = int(raw.execute("PRAGMA synchronous").fetchone()[0])  # 2 FULL (the default), 1 NORMAL
        raw.execute("PRAGMA synchronous=NORMAL")
        try:
            yield conn
        finally:
            if conn.in_transaction():  # the mode can only change outside a transaction
                conn.rollback()
            if getattr(raw, "in_transaction", False):  # a write interrupted below SQLAlchemy
                raw.rollback()
            raw.execute(f"PRAGMA synchronous={before}")


def run_write(engine: Engine, fn: Callable[[Session], T], tries: int = MAX_WRITE_TRIES, *,
              synced: bool = True) -> T:
    """Run `fn(session)` in its own committed write transaction, retrying transient failures.

    `fn` must be safe to re-run (it re-reads whatever it decides on). ValueError raised by `fn`
    is never retried. Retries stop after `tries` attempts or once BUSY_TIMEOUT_S has passed
    (a lock held that long is not contention); the last database error then propagates.
    `synced=False`: on SQLite, commit without syncing to disk (`_unsynced`), only for rows that
    are derived from stored ones and recomputed when lost.
    """
    deadline = time.monotonic() + BUSY_TIMEOUT_S
    for attempt in range(tries):
        try:
            if synced:
                with session_scope(engine) as session:
                    return fn(session)
            with _unsynced(engine) as bind, session_scope(bind) as session:  # type: ignore[arg-type]
                return fn(session)
        except DBAPIError as exc:
            last = attempt == tries - 1 or time.monotonic() > deadline
            if last or not _is_transient(exc):
                raise
            # deterministic back-off, staggered by process id so competing writers desynchronise
            time.sleep(_BACKOFF_S * (2**attempt) * (1 + (os.getpid() % 7) / 7))
    raise AssertionError("unreachable")


def migrations_dir() -> Path:
    """The Alembic script folder shipped inside the `db` package."""
    return Path(__file__).resolve().parent / "migrations"


def alembic_config(engine: Engine | None = None):  # noqa: ANN201 (alembic.config.Config)
    """An Alembic Config built in code (no alembic.ini needed, any working directory)."""
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(migrations_dir()))
    if engine is not None:
        cfg.attributes["engine"] = engine
    return cfg


def head_revision() -> str:
    """The latest migration revision id shipped with the code."""
    from alembic.script import ScriptDirectory

    return ScriptDirectory.from_config(alembic_config()).get_current_head()


def current_revision(engine: Engine) -> str | None:
    """The Alembic revision the database is at (None: not initialised)."""
    from alembic.runtime.migration import MigrationContext

    with engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


def init_db(url: str | URL, *, synchronous: str = "FULL") -> Engine:
    """Create or migrate the schema at `url` to the latest revision; returns an engine
    (`synchronous`: see `make_engine`).

    ValueError with a one-line message when the location cannot be written.
    """
    from alembic import command

    check_sqlite_location(url, create=True)
    path = sqlite_path(url)
    if path is not None and path.is_file():
        check_not_foreign(path, url)  # before anything (WAL mode, permissions) touches the file
        restrict_permissions(path)
    engine = make_engine(url, synchronous=synchronous)
    with _unreachable_as_value_error(url, engine):
        check_revision_known(engine, url)
        command.upgrade(alembic_config(engine), "head")
        check_schema(engine, url)
        _record_token_key(engine)
    return engine


def check_not_foreign(path: Path, url: str | URL | None = None) -> None:
    """Refuse the SQLite file `path` when it holds tables but no schema version (another program's
    database, which `init_db` would otherwise fill with the study's tables) or is no SQLite
    database at all. Read through a read-only connection: nothing is changed."""
    import sqlite3

    if path.stat().st_size == 0:
        return  # a new, empty database
    where = f" {describe_url(url)}" if url is not None else f" {path}"
    try:
        conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            names = [r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
        finally:
            conn.close()
    except sqlite3.DatabaseError as exc:
        if "not a database" in str(exc):
            raise SchemaError(f"the file{where} is not a SQLite database ({exc}); nothing was changed") from None
        return  # locked, unreadable, damaged: the engine reports it (check_schema)
    names = [n for n in names if not n.startswith("sqlite_")]
    if names and "alembic_version" not in names:
        shown = ", ".join(sorted(names)[:5]) + (", ..." if len(names) > 5 else "")
        raise SchemaError(
            f"the file{where} is not a pecan-study database (it has the tables {shown} and no schema "
            "version); nothing was changed: give a new file, or this study's database"
        )


def schema_problems(engine: Engine) -> list[str]:
    """What is wrong with the migrated schema: every table and column of `db.models` must be
    there, and on SQLite `PRAGMA quick_check` must say ok. Empty: nothing found."""
    from db.models import ALL_METADATA

    problems = []
    inspector = inspect(engine)
    present = set(inspector.get_table_names())
    missing = [t.name for md in ALL_METADATA for t in md.sorted_tables if t.name not in present]
    if missing:
        problems.append(f"missing tables: {', '.join(missing)}")
    for md in ALL_METADATA:
        for table in md.sorted_tables:
            if table.name not in present:
                continue
            have = {c["name"] for c in inspector.get_columns(table.name)}
            gone = [c.name for c in table.columns if c.name not in have]
            if gone:
                problems.append(f"table {table.name} lacks the columns {', '.join(gone)}")
    if engine.dialect.name == "sqlite":
        from sqlalchemy import text

        with engine.connect() as conn:
            report = [str(r[0]) for r in conn.execute(text("PRAGMA quick_check(5)"))]
        if report != ["ok"]:
            problems.append(f"SQLite quick_check: {'; '.join(report)}")
    return problems


def check_schema(engine: Engine, url: str | URL | None = None) -> None:
    """SchemaError (one line, naming what is missing or damaged) unless `schema_problems` is empty."""
    try:
        problems = schema_problems(engine)
    except DBAPIError as exc:  # a file so damaged that SQLite cannot even read its catalogue
        problems = [f"cannot read its schema: {one_line(exc.orig)}"]
    if problems:
        engine.dispose()
        where = f" {describe_url(url)}" if url is not None else ""
        raise SchemaError(
            f"database{where} is damaged ({'; '.join(problems)}); nothing was changed: restore it from a "
            "backup (pecan-study db init does not repair it)"
        )


def _record_token_key(engine: Engine) -> None:
    """Make (SQLite: beside the file) and record the link-token key now, or refuse a key that is
    not the database's (`db.tokens.TokenKeyMismatch`); a PostgreSQL database with no key
    configured is left for the first command that needs one to refuse."""
    from db import tokens

    try:
        tokens.token_key(engine)
    except tokens.TokenKeyMismatch:
        engine.dispose()
        raise
    except tokens.TokenKeyError:
        pass


def known_revisions() -> set[str]:
    """Every migration revision id shipped with the code."""
    from alembic.script import ScriptDirectory

    return {rev.revision for rev in ScriptDirectory.from_config(alembic_config()).walk_revisions()}


def check_revision_known(engine: Engine, url: str | URL | None = None) -> str | None:
    """The database's revision; NewerSchemaError when this code does not know it (a newer
    version of the software migrated it), so nothing reads or migrates it by mistake."""
    rev = current_revision(engine)
    if rev is not None and rev not in known_revisions():
        engine.dispose()
        where = f" ({describe_url(url)})" if url is not None else ""
        raise NewerSchemaError(
            f"this database was made by a newer version (revision {rev}){where}; this version "
            f"of pecan-study knows schema versions up to {head_revision()}; install the newer "
            "pecan-study to use it (nothing was read or changed)"
        )
    return rev


@contextlib.contextmanager
def _unreachable_as_value_error(url: str | URL, engine: Engine) -> Iterator[None]:
    """Dispose of `engine` and raise a one-line ValueError when the database cannot be opened."""
    try:
        yield
    except OperationalError as exc:
        engine.dispose()
        raise ValueError(
            f"cannot open database {describe_url(url)}: {one_line(exc.orig)}"
        ) from None


def open_existing(url: str | URL) -> Engine:
    """An engine for a database that must already exist with the study schema (any revision)."""
    check_sqlite_location(url, create=False)
    engine = make_engine(url)
    with _unreachable_as_value_error(url, engine):
        rev = check_revision_known(engine, url)
    if rev is None or "participants" not in inspect(engine).get_table_names():
        engine.dispose()
        raise ValueError(
            f"database {describe_url(url)} has no study schema; run `pecan-study db init`"
        )
    if rev == head_revision():  # an older revision's tables differ: `db init` migrates, then checks
        check_schema(engine, url)
    return engine


def one_line(error: object) -> str:
    """An error message on one line (drivers add hints on further lines)."""
    return " ".join(str(error).split())


def describe_url(url: str | URL) -> str:
    """The URL with any password hidden, for messages."""
    return parse_url(url).render_as_string(hide_password=True)


def as_engine(url_or_engine: str | URL | Engine) -> Engine:
    """`url_or_engine` itself if it is an Engine, else `make_engine(url)` (callers outside `db`
    need not import SQLAlchemy to accept both)."""
    return url_or_engine if isinstance(url_or_engine, Engine) else make_engine(url_or_engine)
