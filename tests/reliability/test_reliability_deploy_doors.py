"""The deployment's doors (issue 33, item 6), each with real processes or files."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable


# ------------------------------------------------------------ scripts/sysdeps.sh and the apt lock
FAKE_APT = """#!/usr/bin/env bash
# fails like apt-get does while another apt holds the lists' lock, $LOCKED times, then succeeds
echo "$*" >> "$CALLS"
n=$(wc -l < "$CALLS")
if [ "$n" -le "$LOCKED" ]; then
  echo "E: Could not get lock /var/lib/apt/lists/lock. It is held by process 4242 (unattended-upgr)" >&2
  exit 100
fi
"""


def _apt_get(tmp_path: Path, locked: int, wait_s: int) -> tuple[subprocess.CompletedProcess, list[str]]:
    """`apt_get update -qq` from scripts/sysdeps.sh against a fake apt-get locked `locked` times."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    (bin_dir / "apt-get").write_text(FAKE_APT)
    (bin_dir / "apt-get").chmod(0o755)
    calls = tmp_path / "calls"
    calls.unlink(missing_ok=True)
    env = dict(os.environ, PATH=f"{bin_dir}:{os.environ['PATH']}", CALLS=str(calls), LOCKED=str(locked),
               APT_RETRY_S="0", APT_LOCK_WAIT_S=str(wait_s))
    done = subprocess.run(["bash", "-c", f"source {ROOT / 'scripts' / 'sysdeps.sh'}; apt_get update -qq"],
                          env=env, capture_output=True, text=True, timeout=60)
    return done, calls.read_text().splitlines() if calls.exists() else []


def test_sysdeps_waits_for_another_apt_to_release_its_lock(tmp_path: Path) -> None:
    done, calls = _apt_get(tmp_path, locked=2, wait_s=600)
    assert done.returncode == 0, done.stderr
    assert len(calls) == 3 and done.stderr.count("another apt holds its lock") == 2
    # the install waits for dpkg's own lock too
    assert all("-o DPkg::Lock::Timeout=600" in c for c in calls)


def test_sysdeps_gives_up_with_apts_message_after_the_wait(tmp_path: Path) -> None:
    done, calls = _apt_get(tmp_path, locked=1000, wait_s=0)
    assert done.returncode == 100 and len(calls) == 1
    assert "Could not get lock" in done.stderr


# ------------------------------------------------------------- scripts/run_app.sh binds to localhost
def _servers_module():  # noqa: ANN202
    import importlib.util

    if "pecan_run_servers" in sys.modules:
        return sys.modules["pecan_run_servers"]
    spec = importlib.util.spec_from_file_location("pecan_run_servers", ROOT / "scripts" / "run_servers.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["pecan_run_servers"] = module
    spec.loader.exec_module(module)
    return module


def listening_addresses(port: int) -> set[str]:
    """The local addresses a socket LISTENs on at `port` (from /proc/net/tcp and tcp6)."""
    import ipaddress

    found = set()
    for name, size in (("tcp", 4), ("tcp6", 16)):
        for line in Path(f"/proc/net/{name}").read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            hex_addr, hex_port = local.split(":")
            if state != "0A" or int(hex_port, 16) != port:
                continue
            raw = bytes.fromhex(hex_addr)
            raw = b"".join(raw[i:i + 4][::-1] for i in range(0, size, 4))  # per-word little-endian
            found.add(str(ipaddress.ip_address(raw)))
    return found


@pytest.mark.slow  # two Streamlit starts, ~15 s each
def test_run_app_listens_on_localhost_unless_told(tmp_path: Path, clean_env: dict) -> None:
    from study_fakes import FAKES_APP

    rs = _servers_module()
    env = dict(clean_env, PECAN_STUDY_RESOURCES=FAKES_APP, PECAN_STUDY_ADMIN_PASSWORD="doors-test-password",
               PECAN_STUDY_ADMIN_HASH_FILE=str(tmp_path / "h"), PECAN_STUDY_WORKERS="0", PYTHONPATH=str(ROOT))
    url = f"sqlite:///{tmp_path / 'study.sqlite'}"
    for told, expected in ((None, {"127.0.0.1"}), ("0.0.0.0", {"0.0.0.0"})):
        e = dict(env, PECAN_STUDY_ADDRESS=told) if told else env
        server = rs.start_server(rs.free_port(), url, str(tmp_path / "models"), e, log=tmp_path / "app.log")
        try:
            server.wait(180)
            assert listening_addresses(server.port) == expected  # before: {'::'} (every interface)
        finally:
            server.stop()


# ------------------------------------------------------------------------ PostgreSQL timeouts
def test_a_postgres_that_never_answers_fails_within_the_connect_timeout(monkeypatch) -> None:
    """A server that accepts the TCP connection and says nothing (a hung host, a firewall that
    half-opens): before, connect() waited forever and so did the page."""
    import socket
    import threading

    from db.session import ENV_PG_CONNECT_TIMEOUT, make_engine

    monkeypatch.setenv(ENV_PG_CONNECT_TIMEOUT, "2")
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(8)
    port = listener.getsockname()[1]
    outcome: list = []

    def connect() -> None:
        started = time.monotonic()
        try:
            make_engine(f"postgresql+psycopg://pecan@127.0.0.1:{port}/pecan").connect()
            outcome.append(("connected", time.monotonic() - started))
        except Exception as exc:  # noqa: BLE001 - the error is the outcome
            outcome.append((type(exc).__name__, time.monotonic() - started))

    thread = threading.Thread(target=connect, daemon=True)
    thread.start()
    thread.join(20)
    listener.close()
    assert outcome, "connect() still waiting after 20 s"
    kind, seconds = outcome[0]
    assert kind == "OperationalError" and seconds < 10, outcome


@pytest.mark.postgres
def test_a_stuck_statement_ends_at_the_statement_timeout(deploy_pg, monkeypatch) -> None:  # noqa: ANN001
    from sqlalchemy import text
    from sqlalchemy.exc import OperationalError

    from db.session import ENV_PG_STATEMENT_TIMEOUT, make_engine

    url = deploy_pg.create_database()
    try:
        default = make_engine(url)
        with default.connect() as conn:
            assert conn.execute(text("SHOW statement_timeout")).scalar() == "1min"  # before: 0 (none)
        default.dispose()
        monkeypatch.setenv(ENV_PG_STATEMENT_TIMEOUT, "1")
        engine = make_engine(url)
        with engine.connect() as conn:
            started = time.monotonic()
            with pytest.raises(OperationalError, match="statement timeout"):
                conn.execute(text("SELECT pg_sleep(5)"))
            assert time.monotonic() - started < 4
        engine.dispose()
        monkeypatch.setenv(ENV_PG_STATEMENT_TIMEOUT, "soon")
        with pytest.raises(ValueError, match="PECAN_STUDY_PG_STATEMENT_TIMEOUT_S must be a whole number"):
            make_engine(url)
    finally:
        deploy_pg.drop_database(url)


# ------------------------------------------------------------------ the CLI's printed participant link
CLI = ("-c", "from study.cli import main; main()")  # `pecan-study ...` from this checkout


def _cli(tmp_path: Path, env: dict, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([PY, *CLI, *args], cwd=tmp_path, env=dict(env, PYTHONPATH=str(ROOT)),
                          capture_output=True, text=True, timeout=120)


def _link(out: str) -> str:
    return next(line.split(": ", 1)[1] for line in out.splitlines() if line.startswith("participant link: "))


def test_the_printed_link_uses_the_base_url_or_the_apps_port(tmp_path: Path, clean_env: dict) -> None:
    url = f"sqlite:///{tmp_path / 'study.sqlite'}"
    env = dict(clean_env, PORT="8601")  # the app runs as `make app PORT=8601`
    done = _cli(tmp_path, env, "participants", "add", "P01", "--study", "driving", "--url", url)
    assert done.returncode == 0, done.stderr
    assert _link(done.stdout).startswith("http://localhost:8601/?token=")  # before: :8501
    env = dict(env, PECAN_STUDY_BASE_URL="https://study.lab.example/")
    done = _cli(tmp_path, env, "participants", "reissue", "P01", "--url", url)
    assert done.returncode == 0, done.stderr
    assert "https://study.lab.example/?token=" in done.stdout
    done = _cli(tmp_path, dict(clean_env), "participants", "add", "P02", "--study", "driving", "--url", url)
    assert _link(done.stdout).startswith("http://localhost:8501/?token=")


# ------------------------------------------------------------------------- export files are 0600
def test_export_files_are_owner_only_like_the_database(tmp_path: Path, clean_env: dict) -> None:
    url = f"sqlite:///{tmp_path / 'study.sqlite'}"
    assert _cli(tmp_path, clean_env, "participants", "add", "P01", "--study", "driving", "--url", url).returncode == 0
    stale = tmp_path / "out" / "trials.csv"  # an earlier export's file, made world-readable
    stale.parent.mkdir()
    stale.write_text("old")
    stale.chmod(0o644)
    old_umask = os.umask(0o022)
    try:
        done = _cli(tmp_path, clean_env, "db", "export", "--url", url, "--out", str(tmp_path / "out"),
                    "--study", "driving")
        fresh = _cli(tmp_path, clean_env, "db", "export", "--url", url, "--out", str(tmp_path / "new" / "dir"))
    finally:
        os.umask(old_umask)
    assert done.returncode == 0 and fresh.returncode == 0, done.stderr + fresh.stderr
    files = sorted((tmp_path / "out").iterdir()) + sorted((tmp_path / "new" / "dir").iterdir())
    assert len(files) > 20 and {"sessions.csv", "trials.csv", "data_dictionary.csv"} <= {f.name for f in files}
    modes = {f.name: stat.S_IMODE(f.stat().st_mode) for f in files}
    assert set(modes.values()) == {0o600}, modes  # before: 0644 (the umask's)
    assert stat.S_IMODE((tmp_path / "new" / "dir").stat().st_mode) == 0o700
    assert stat.S_IMODE((tmp_path / "study.sqlite").stat().st_mode) == 0o600


# ------------------------------------------------ the generated console password: a 0600 file, not stdout
def test_a_generated_password_goes_to_a_private_file_not_to_the_terminal(tmp_path: Path, clean_env: dict) -> None:
    import bcrypt

    hash_file = tmp_path / "secrets" / "admin_password.hash"
    env = dict(clean_env, PECAN_STUDY_ADMIN_HASH_FILE=str(hash_file), PYTHONPATH=str(ROOT),
               PECAN_STUDY_DB_URL=f"sqlite:///{tmp_path / 'study.sqlite'}")
    old_umask = os.umask(0o022)
    try:  # what scripts/run_app.sh runs first; under systemd its output is the journal
        done = subprocess.run([PY, "-m", "study.app.auth"], env=env, cwd=tmp_path, capture_output=True,
                              text=True, timeout=120)
    finally:
        os.umask(old_umask)
    assert done.returncode == 0, done.stderr
    shown = tmp_path / "secrets" / "admin_password.txt"
    password = shown.read_text().strip()
    assert len(password) >= 12 and bcrypt.checkpw(password.encode(), hash_file.read_bytes().strip())
    assert password not in done.stdout + done.stderr  # before: printed on stdout
    assert str(shown) in done.stdout
    assert stat.S_IMODE(shown.stat().st_mode) == 0o600 and stat.S_IMODE(hash_file.stat().st_mode) == 0o600
    again = subprocess.run([PY, "-m", "study.app.auth"], env=env, cwd=tmp_path, capture_output=True, text=True,
                           timeout=120)
    assert again.returncode == 0 and again.stdout == "" and shown.read_text().strip() == password


# ---------------------------------------------------------------- no token in the app's own logs
def test_a_mistyped_link_leaves_no_part_of_the_token_in_the_events(tmp_path: Path) -> None:
    from sqlalchemy import select

    from db import models as m
    from db import enrollment
    from db.models import utcnow
    from db.session import init_db, session_scope
    from study.engine.session import EngineError, SessionEngine
    from study_fakes import fake_driving_resources

    engine = init_db(f"sqlite:///{tmp_path / 'study.sqlite'}")
    enrollment.ensure_study(engine, "driving", "t", ["pecan", "aprel"], now=utcnow())
    token = enrollment.register_participant(engine, "P01", "driving", now=utcnow()).token
    typo = token[:-1] + ("A" if token[-1] != "A" else "B")  # one character off a valid link
    with pytest.raises(EngineError):
        SessionEngine.open(engine, typo, resources=fake_driving_resources())
    with session_scope(engine, read_only=True) as s:
        rows = s.execute(select(m.Event.kind, m.Event.message, m.Event.payload)).all()
    engine.dispose()
    assert any(p and p.get("reason") == "bad_token" for _, _, p in rows)
    logged = repr(rows)
    assert token[:6] not in logged and typo[-6:] not in logged  # before: "token_prefix": token[:6] + "…"


# ---------------------------------------------------------------- logout revokes the console cookie
def test_logout_revokes_a_copied_console_cookie(tmp_path: Path, monkeypatch) -> None:
    from streamlit.testing.v1 import AppTest

    from db.session import init_db
    from study.app import console_session, dev
    from study_fakes import FAKES_APP

    url = f"sqlite:///{tmp_path / 'app.sqlite'}"
    for k, v in {"PECAN_STUDY_DB_URL": url, dev.ENV: FAKES_APP, "PECAN_STUDY_ADMIN_PASSWORD": "doors-test-password",
                 "PECAN_STUDY_ADMIN_HASH_FILE": str(tmp_path / "h"),
                 console_session.ENV_KEY_FILE: str(tmp_path / "session.key")}.items():
        monkeypatch.setenv(k, v)
    dev.clear_cache()
    engine = init_db(url)
    main = str(ROOT / "study" / "app" / "main.py")
    sent: dict[str, str | None] = {"cookie": None}  # what the next browser sends
    monkeypatch.setattr(console_session, "from_browser", lambda: sent["cookie"])

    def console_open() -> bool:
        at = AppTest.from_file(main, default_timeout=60).run()
        assert not at.exception
        return "Password" not in [t.label for t in at.text_input]

    at = AppTest.from_file(main, default_timeout=60).run()
    at.text_input(key="admin_pw").input("doors-test-password")
    next(b for b in at.button if b.label == "Log in").click().run()
    import re

    frame = next(f.proto.srcdoc for f in at.get("iframe") if console_session.COOKIE in f.proto.srcdoc)
    cookie = re.search(rf"{console_session.COOKIE}=([A-Za-z0-9.]+);", frame).group(1)  # what the browser keeps
    sent["cookie"] = cookie  # copied to another browser (or a second tab)
    assert console_open()
    next(b for b in at.sidebar.button if b.key == "logout").click().run()
    assert not console_open()  # before: the copy still opened the console for 12 h
    assert console_session.revoked(engine, cookie)
    # a new login is not affected, and expired revocations are cleaned up when the next is written
    fresh = console_session.issue()
    assert console_session.logged_in(engine, fresh)
    later = console_session.issue(now=time.time() + console_session.CONSOLE_SESSION_S + 60)
    assert console_session.revoke(engine, later, now=time.time() + console_session.CONSOLE_SESSION_S + 60)
    assert not console_session.revoked(engine, cookie)  # its row is gone: it has expired anyway
    assert not console_session.revoke(engine, "forged.cookie.value")
    dev.clear_cache()
    engine.dispose()


# ------------------------------------------------------- db init / db info check the schema
def _digest(path: Path) -> str:
    """The database file and its WAL, if any."""
    import hashlib

    wal = Path(f"{path}-wal")
    return hashlib.sha256(path.read_bytes() + (wal.read_bytes() if wal.exists() else b"")).hexdigest()


def _sql(path: Path, *statements: str) -> None:
    import sqlite3

    conn = sqlite3.connect(path)
    try:
        for s in statements:
            conn.execute(s)
        conn.commit()
    finally:
        conn.close()


def _study_db(tmp_path: Path, clean_env: dict) -> tuple[Path, str]:
    path = tmp_path / "study.sqlite"
    url = f"sqlite:///{path}"
    done = _cli(tmp_path, clean_env, "participants", "add", "P01", "--study", "driving", "--url", url)
    assert done.returncode == 0, done.stderr
    return path, url


def _one_line_error(done: subprocess.CompletedProcess, *needles: str) -> None:
    assert done.returncode == 1, done.stdout + done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    for needle in needles:
        assert needle in done.stderr, done.stderr


def test_db_init_and_info_refuse_a_database_missing_a_table(tmp_path: Path, clean_env: dict) -> None:
    path, url = _study_db(tmp_path, clean_env)
    ok = _cli(tmp_path, clean_env, "db", "info", "--url", url)
    assert ok.returncode == 0 and "schema check: ok" in ok.stdout, ok.stderr
    _sql(path, "DROP TABLE attempt_outcomes", "DROP TABLE attempts")
    before = _digest(path)
    for command in ("init", "info"):  # before: "is at schema version 0005", and a row count table
        done = _cli(tmp_path, clean_env, "db", command, "--url", url)
        _one_line_error(done, "is damaged", "missing tables: attempts, attempt_outcomes")
    assert _digest(path) == before


def test_db_info_reports_a_damaged_sqlite_file(tmp_path: Path, clean_env: dict) -> None:
    import sqlite3

    path, url = _study_db(tmp_path, clean_env)
    conn = sqlite3.connect(path)  # enough rows for the events table to span many pages
    conn.executemany("INSERT INTO events (kind, message, created_at) VALUES ('note', ?, '2026-01-01 00:00:00')",
                     [("x" * 200,) for _ in range(2000)])
    conn.commit()
    conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    page = conn.execute("PRAGMA page_size").fetchone()[0]
    pages = conn.execute("PRAGMA page_count").fetchone()[0]
    conn.close()
    with path.open("r+b") as fh:  # a torn write in the middle of the file
        fh.seek(page * (pages // 2))
        fh.write(b"\xff" * page)
    for command in ("info", "init"):
        done = _cli(tmp_path, clean_env, "db", command, "--url", url)
        _one_line_error(done, "is damaged")
        assert "quick_check" in done.stderr or "malformed" in done.stderr


def test_a_foreign_sqlite_file_is_refused_and_left_unchanged(tmp_path: Path, clean_env: dict) -> None:
    path = tmp_path / "notes.sqlite"
    _sql(path, "CREATE TABLE notes (id INTEGER PRIMARY KEY, body TEXT)", "INSERT INTO notes (body) VALUES ('my thesis notes')")
    path.chmod(0o644)
    before = _digest(path)
    url = f"sqlite:///{path}"
    for args in (("db", "init"), ("participants", "add", "P01", "--study", "driving")):
        done = _cli(tmp_path, clean_env, *args, "--url", url)  # before: the study's tables were added
        _one_line_error(done, "is not a pecan-study database", "notes")
    assert _digest(path) == before
    assert stat.S_IMODE(path.stat().st_mode) == 0o644 and not Path(f"{path}-wal").exists()
