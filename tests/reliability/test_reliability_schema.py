"""A database from a future schema version (issue 19 D8): every command refuses it with one line
naming the revision, and nothing reads or changes it (no 40-line alembic traceback, no silent read)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
from sqlalchemy import text

from db import enrollment
from db.models import utcnow
from db.export import read_tables
from db.session import NewerSchemaError, init_db, open_existing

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


def test_known_older_revisions_still_open(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'ok.sqlite'}"
    init_db(url).dispose()
    open_existing(url).dispose()
