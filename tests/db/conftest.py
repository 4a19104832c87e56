"""Fixtures of the database suite: every `db_url` test runs on SQLite and on PostgreSQL.

PostgreSQL: with env `PECAN_TEST_PG_URL` (a server where that user may CREATE DATABASE) that
server is used; otherwise a throwaway cluster is started from the server binaries
(`/usr/lib/postgresql/*/bin`, or env `PECAN_PG_BIN`): `initdb` into a temp dir, `pg_ctl start` on a
free localhost port with its unix socket in the temp dir, stopped at the end of the session. As
root the cluster runs as the `postgres` system user (initdb refuses root). Each test gets a fresh
database. Without binaries the PostgreSQL variants are skipped, except when env `CI` is `true`:
then they fail. Under pytest-xdist every worker that runs a PostgreSQL test starts its own cluster
(own temp folder, own free port), so workers never share state. (An `xdist_group` mark to keep
them on one worker would not help: with pytest 9.2 and xdist 3.8 `--dist loadgroup` ignores it,
since xdist renames `item._nodeid`, which pytest 9 no longer reads.)
"""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import tempfile
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from db.session import init_db

BACKENDS = ["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)]


def find_pg_bin() -> Path | None:
    """The folder holding initdb/pg_ctl: env PECAN_PG_BIN if set (nothing else is then tried),
    else PATH, else the newest `/usr/lib/postgresql/<version>/bin`."""
    if os.environ.get("PECAN_PG_BIN"):
        candidates = [os.environ["PECAN_PG_BIN"]]
    else:
        which = shutil.which("initdb")
        debian = glob.glob("/usr/lib/postgresql/*/bin")
        candidates = [str(Path(which).parent) if which else ""]
        candidates += sorted(debian, key=lambda p: int(p.split("/")[-2]), reverse=True)
    for folder in candidates:
        if folder and (Path(folder) / "initdb").is_file() and (Path(folder) / "pg_ctl").is_file():
            return Path(folder)
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PgServer:
    """A PostgreSQL server the tests may create throwaway databases on."""

    def __init__(self, admin_url: str) -> None:
        self.admin_url = admin_url  # SQLAlchemy URL of a maintenance database

    def _admin(self, sql: str) -> None:
        import psycopg
        from sqlalchemy.engine import make_url

        u = make_url(self.admin_url)
        with psycopg.connect(
            host=u.host, port=u.port, user=u.username, password=u.password,
            dbname=u.database or "postgres", autocommit=True,
        ) as conn:
            conn.execute(sql)

    def create_database(self) -> str:
        """A new empty database; returns its SQLAlchemy URL."""
        from sqlalchemy.engine import make_url

        name = f"pecan_test_{uuid.uuid4().hex[:12]}"
        self._admin(f'CREATE DATABASE "{name}"')
        return make_url(self.admin_url).set(database=name).render_as_string(hide_password=False)

    def drop_database(self, url: str) -> None:
        """Drop a database made by `create_database` (disconnecting leftover clients)."""
        from sqlalchemy.engine import make_url

        self._admin(f'DROP DATABASE IF EXISTS "{make_url(url).database}" WITH (FORCE)')


class PgCluster(PgServer):
    """A throwaway cluster in a temp dir, run as the `postgres` user when we are root."""

    def __init__(self, bin_dir: Path) -> None:
        self.bin = bin_dir
        self.as_root = os.geteuid() == 0
        self.dir = Path(tempfile.mkdtemp(prefix="pecan-pg-"))
        if self.as_root:
            _ensure_postgres_user()
            shutil.chown(self.dir, "postgres", "postgres")
        self.data = self.dir / "data"
        self._run("initdb", "-D", str(self.data), "-U", "postgres", "-A", "trust",
                  "-E", "UTF8", "--locale=C", "--no-sync")
        for attempt in range(3):
            self.port = _free_port()
            opts = (f"-F -c listen_addresses=127.0.0.1 -p {self.port} -k {self.dir} "
                    "-c full_page_writes=off -c synchronous_commit=off -c max_connections=60")
            try:
                self._run("pg_ctl", "-D", str(self.data), "-l", str(self.dir / "log"), "-w",
                          "-t", "60", "-o", opts, "start")
                break
            except RuntimeError:
                if attempt == 2:
                    raise
        super().__init__(f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/postgres")

    def _run(self, tool: str, *args: str) -> None:
        cmd = [str(self.bin / tool), *args]
        if self.as_root:
            cmd = ["runuser", "-u", "postgres", "--", *cmd]
        done = subprocess.run(cmd, capture_output=True, text=True, cwd=self.dir, timeout=120)
        if done.returncode != 0:
            log = self.dir / "log"
            tail = log.read_text()[-2000:] if log.exists() else ""
            raise RuntimeError(f"{tool} failed ({done.returncode}): {done.stderr.strip()}\n{tail}")

    def stop(self) -> None:
        """Stop the server and delete its folder."""
        try:
            self._run("pg_ctl", "-D", str(self.data), "-m", "immediate", "-w", "stop")
        finally:
            shutil.rmtree(self.dir, ignore_errors=True)


def _ensure_postgres_user() -> None:
    try:
        import pwd

        pwd.getpwnam("postgres")
    except KeyError:
        subprocess.run(["useradd", "--system", "--no-create-home", "--shell", "/usr/sbin/nologin",
                        "postgres"], check=True, capture_output=True)


def postgres_missing() -> None:
    """Skip the calling test, or fail it when env CI is `true` (CI must run PostgreSQL tests)."""
    reason = ("no PostgreSQL server binaries (initdb, pg_ctl) found; install Debian's "
              "`postgresql` (scripts/sysdeps.sh) or set PECAN_TEST_PG_URL")
    if os.environ.get("CI") == "true":
        pytest.fail(reason + " (CI=true: PostgreSQL tests must run)")
    pytest.skip(reason)


@pytest.fixture
def pg_missing_handler():  # noqa: ANN201
    """`postgres_missing` and `find_pg_bin`, for the tests of this fixture's own behaviour."""
    return postgres_missing, find_pg_bin


@pytest.fixture(scope="session")
def pg_server() -> Iterator[PgServer]:
    """The PostgreSQL server of this test session (external or a throwaway cluster)."""
    external = os.environ.get("PECAN_TEST_PG_URL")
    if external:
        yield PgServer(external)
        return
    bin_dir = find_pg_bin()
    if bin_dir is None:
        postgres_missing()
    cluster = PgCluster(bin_dir)
    try:
        yield cluster
    finally:
        cluster.stop()


@pytest.fixture(params=BACKENDS)
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """URL of a fresh, empty database: a SQLite file, then a PostgreSQL database."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'study.sqlite'}"
        return
    # the link-token key of a server database (db/tokens.py): in the test's folder, not data/
    request.getfixturevalue("monkeypatch").setenv("PECAN_STUDY_TOKEN_KEY_FILE", str(tmp_path / "token.key"))
    server: PgServer = request.getfixturevalue("pg_server")
    url = server.create_database()
    try:
        yield url
    finally:
        server.drop_database(url)


@pytest.fixture
def sqlite_url(tmp_path: Path) -> str:
    """URL of a fresh SQLite file, for checks that do not depend on the backend (CLI messages)."""
    return f"sqlite:///{tmp_path / 'study.sqlite'}"


@pytest.fixture
def engine(db_url: str):  # noqa: ANN201 (sqlalchemy.Engine)
    """An engine on a freshly migrated database of each backend."""
    eng = init_db(db_url)
    yield eng
    eng.dispose()
