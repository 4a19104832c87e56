"""Link-token keys that follow the deployment (issue 33, item 1), with real processes.

On PostgreSQL the key used to come from `data/token.key` in each working directory: a second host,
or a `participants add` run from another directory, made its own key and every link it issued (or
was asked to open) silently failed. Now a PostgreSQL database needs the key configured
(PECAN_STUDY_TOKEN_KEY / PECAN_STUDY_TOKEN_KEY_FILE), the database keeps the key's fingerprint, and
a process with another key is refused at start, the message naming the variable to set.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
K1, K2 = "1" * 48, "2" * 48

pytestmark = [pytest.mark.postgres]


def _run(cwd: Path, env: dict, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """`python <args>` in `cwd` with this checkout importable, as a separate process."""
    env = dict(env, PYTHONPATH=str(ROOT))
    return subprocess.run([PY, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


CLI = ("-c", "from study.cli import main; main()")  # `pecan-study ...` from this checkout


def _add(cwd: Path, env: dict, code: str) -> subprocess.CompletedProcess:
    return _run(cwd, env, *CLI, "participants", "add", code, "--study", "driving")


def _token(out: str) -> str:
    return next(line.split(": ", 1)[1] for line in out.splitlines() if line.startswith("resume token: "))


@pytest.fixture()
def pg_url(deploy_pg):  # noqa: ANN001, ANN201
    url = deploy_pg.create_database()
    yield url
    deploy_pg.drop_database(url)


def test_postgres_without_a_key_is_refused_and_no_key_file_appears_in_the_working_directory(
        pg_url: str, tmp_path: Path, clean_env: dict) -> None:
    env = dict(clean_env, PECAN_STUDY_DB_URL=pg_url)
    done = _add(tmp_path, env, "P01")
    assert done.returncode == 1, done.stdout + done.stderr
    assert "PECAN_STUDY_TOKEN_KEY" in done.stderr and "PECAN_STUDY_TOKEN_KEY_FILE" in done.stderr
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "data" / "token.key").exists()
    # the app's start-up check says the same (scripts/run_app.sh runs it before Streamlit)
    start = _run(tmp_path, env, "-m", "study.app.auth")
    assert start.returncode == 1 and "PECAN_STUDY_TOKEN_KEY" in start.stderr, start.stderr


def test_two_working_directories_share_links_and_another_key_is_refused_at_start(
        pg_url: str, tmp_path: Path, clean_env: dict) -> None:
    host_a, host_b = tmp_path / "a", tmp_path / "b"
    host_a.mkdir(), host_b.mkdir()
    common = dict(clean_env, PECAN_STUDY_DB_URL=pg_url, PECAN_STUDY_ADMIN_PASSWORD="deploy-keys-test-pw")
    init = _run(host_a, common, *CLI, "db", "init")
    assert init.returncode == 0, init.stderr
    added = _add(host_a, dict(common, PECAN_STUDY_TOKEN_KEY=K1), "P01")
    assert added.returncode == 0, added.stderr
    token = _token(added.stdout)
    # host B, another working directory, the same key: the link opens there
    probe = ("import sys; from db.session import open_existing; from db import study_sessions as r; "
             f"e = open_existing({pg_url!r}); s = r.get_session_by_token(e, {token!r}); "
             "print(s.code if s else 'NONE')")
    opened = _run(host_b, dict(common, PECAN_STUDY_TOKEN_KEY=K1), "-c", probe)
    assert opened.returncode == 0 and opened.stdout.strip() == "P01", opened.stdout + opened.stderr
    ok = _run(host_b, dict(common, PECAN_STUDY_TOKEN_KEY=K1), "-m", "study.app.auth")
    assert ok.returncode == 0, ok.stderr
    # host B with another key: refused at start, naming the variable; and by the CLI
    wrong = _run(host_b, dict(common, PECAN_STUDY_TOKEN_KEY=K2), "-m", "study.app.auth")
    assert wrong.returncode == 1, wrong.stdout + wrong.stderr
    assert "not the key this database's participant links were issued under" in wrong.stderr
    assert "PECAN_STUDY_TOKEN_KEY" in wrong.stderr
    other = _add(host_b, dict(common, PECAN_STUDY_TOKEN_KEY=K2), "P02")
    assert other.returncode == 1 and "PECAN_STUDY_TOKEN_KEY" in other.stderr, other.stdout + other.stderr
    # a key file holding the right key is the same key
    key_file = tmp_path / "shared.key"
    key_file.write_text(K1 + "\n")
    via_file = _add(host_b, dict(common, PECAN_STUDY_TOKEN_KEY_FILE=str(key_file)), "P03")
    assert via_file.returncode == 0, via_file.stderr
    assert not (host_a / "data").exists() and not (host_b / "data").exists()


def test_a_server_started_with_another_key_exits_at_start(pg_url: str, tmp_path: Path, clean_env: dict) -> None:
    """scripts/run_app.sh (what systemd runs) stops before Streamlit starts, with the message."""
    common = dict(clean_env, PECAN_STUDY_DB_URL=pg_url, PECAN_STUDY_ADMIN_PASSWORD="deploy-keys-test-pw",
                  PYTHONPATH=str(ROOT), PY=PY, PORT="1")  # port 1: were Streamlit reached, it would fail anyway
    assert _add(tmp_path, dict(common, PECAN_STUDY_TOKEN_KEY=K1), "P01").returncode == 0
    done = subprocess.run(["bash", str(ROOT / "scripts" / "run_app.sh")], cwd=tmp_path,
                          env=dict(common, PECAN_STUDY_TOKEN_KEY=K2), capture_output=True, text=True, timeout=120)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "PECAN_STUDY_TOKEN_KEY" in done.stderr and "streamlit" not in done.stdout.lower()


def test_forget_token_key_lets_a_new_key_be_recorded(pg_url: str, tmp_path: Path, clean_env: dict) -> None:
    common = dict(clean_env, PECAN_STUDY_DB_URL=pg_url)
    assert _add(tmp_path, dict(common, PECAN_STUDY_TOKEN_KEY=K1), "P01").returncode == 0
    refused = _run(tmp_path, dict(common, PECAN_STUDY_TOKEN_KEY=K2), *CLI, "db", "forget-token-key")
    assert refused.returncode == 1 and "--yes" in refused.stderr
    forgot = _run(tmp_path, common, *CLI, "db", "forget-token-key", "--yes")
    assert forgot.returncode == 0, forgot.stderr
    assert _add(tmp_path, dict(common, PECAN_STUDY_TOKEN_KEY=K2), "P02").returncode == 0
    assert _add(tmp_path, dict(common, PECAN_STUDY_TOKEN_KEY=K1), "P03").returncode == 1


def test_sqlite_key_follows_the_database_file_not_the_working_directory(tmp_path: Path, clean_env: dict) -> None:
    db = tmp_path / "study" / "study.sqlite"
    env = dict(clean_env, PECAN_STUDY_DB_URL=f"sqlite:///{db}")
    (tmp_path / "one").mkdir(), (tmp_path / "two").mkdir()
    added = _add(tmp_path / "one", env, "P01")
    assert added.returncode == 0, added.stderr
    token = _token(added.stdout)
    probe = ("from db.session import open_existing; from db import study_sessions as r; "
             f"e = open_existing('sqlite:///{db}'); print(bool(r.get_session_by_token(e, {token!r})))")
    assert _run(tmp_path / "two", env, "-c", probe).stdout.strip() == "True"
    assert (db.parent / "study.sqlite.token-key").is_file()
    assert oct(os.stat(db.parent / "study.sqlite.token-key").st_mode & 0o777) == "0o600"
