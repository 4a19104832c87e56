"""`pecan-study db ...` and `participants ...`: output, exit status, one-line errors, no partial writes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from db.export import load_csv_export
from db.repository import list_sessions
from db.session import init_db
from study.cli import db_cmd, participants_cmd


@pytest.fixture(scope="module")
def cli() -> typer.Typer:
    """Only this area's command groups, so other areas' commands cannot break these tests."""
    app = typer.Typer()
    db_cmd.register(app)
    participants_cmd.register(app)
    return app


def run(cli: typer.Typer, *args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args))
    return result.exit_code, result.stdout, result.stderr


def _one_line_error(code: int, out: str, err: str, needle: str) -> None:
    assert code != 0
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], err
    assert "Traceback" not in out + err


def test_init_info_add_list_export(cli, db_url: str, tmp_path: Path) -> None:
    code, out, _ = run(cli, "db", "init", "--url", db_url)
    assert code == 0 and "schema version 0001" in out
    outs = []
    for c in ("P01", "P02", "P03"):
        code, out, err = run(cli, "participants", "add", c, "--study", "driving", "--url", db_url)
        assert code == 0, err
        outs.append(out)
    assert "condition order 0: pecan -> aprel" in outs[0]
    assert "condition order 1: aprel -> pecan" in outs[1]
    assert "condition order 0: pecan -> aprel" in outs[2]
    code, out, _ = run(cli, "participants", "withdraw", "P01", "--url", db_url)
    assert code == 0
    code, out, _ = run(cli, "participants", "add", "P04", "--study", "driving", "--url", db_url)
    assert "condition order 0" in out  # rebalanced after the withdrawal
    code, out, _ = run(cli, "participants", "list", "--url", db_url)
    assert code == 0
    lines = out.strip().splitlines()
    assert lines[0].split()[:3] == ["code", "study", "#"] and len(lines) == 5
    assert "withdrawn" in lines[1] and lines[1].startswith("P01")
    code, out, _ = run(cli, "db", "info", "--url", db_url)
    assert code == 0 and "schema version: 0001 (latest)" in out
    counts = dict(line.split() for line in out.splitlines() if line.startswith("  "))
    assert counts["participants"] == "4" and counts["sessions"] == "4" and counts["studies"] == "1"
    code, out, _ = run(cli, "db", "export", "--out", str(tmp_path / "exp"), "--url", db_url)
    assert code == 0 and "wrote 11 files" in out
    assert list(load_csv_export(tmp_path / "exp")["participants"]["code"]) == ["P01", "P02", "P03", "P04"]


def test_url_defaults_to_env(cli, tmp_path: Path, monkeypatch) -> None:
    url = f"sqlite:///{tmp_path / 'env.sqlite'}"
    monkeypatch.setenv("PECAN_STUDY_DB_URL", url)
    assert run(cli, "participants", "add", "E01", "--study", "robot")[0] == 0
    assert [s.participant.code for s in list_sessions(init_db(url))] == ["E01"]


def test_default_sqlite_file_lives_under_data(cli, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.delenv("PECAN_STUDY_DB_URL", raising=False)
    monkeypatch.chdir(tmp_path)
    assert run(cli, "db", "init")[0] == 0
    assert (tmp_path / "data" / "study.sqlite").is_file()


def test_duplicate_code_fails_without_writing(cli, db_url: str) -> None:
    assert run(cli, "participants", "add", "P01", "--study", "robot", "--url", db_url)[0] == 0
    _one_line_error(*run(cli, "participants", "add", "P01", "--study", "robot", "--url", db_url),
                    "participant code 'P01' already exists")
    assert len(list_sessions(init_db(db_url))) == 1


def test_unknown_study_lists_valid_ids_and_writes_nothing(cli, tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'x.sqlite'}"
    _one_line_error(*run(cli, "participants", "add", "P01", "--study", "nope", "--url", url),
                    "valid studies: driving, followup, robot")
    assert not (tmp_path / "x.sqlite").exists()


def test_bad_code_is_named(cli, tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'x.sqlite'}"
    _one_line_error(*run(cli, "participants", "add", "Jane Doe", "--study", "robot", "--url", url),
                    "invalid participant code 'Jane Doe'")


@pytest.mark.parametrize("command", [["db", "init"], ["participants", "add", "P1", "--study", "robot"]])
def test_unwritable_database_path(cli, tmp_path: Path, command: list[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    url = f"sqlite:///{blocker / 'db.sqlite'}"
    _one_line_error(*run(cli, *command, "--url", url), "is a file")


@pytest.mark.parametrize("command", [["db", "info"], ["participants", "list"],
                                     ["db", "export", "--out", "OUT"]])
def test_reading_commands_refuse_a_missing_database(cli, tmp_path: Path, command) -> None:
    command = [str(tmp_path / "out") if c == "OUT" else c for c in command]
    url = f"sqlite:///{tmp_path / 'missing.sqlite'}"
    _one_line_error(*run(cli, *command, "--url", url), "no database at")
    assert not (tmp_path / "missing.sqlite").exists() and not (tmp_path / "out").exists()


def test_unreachable_postgres_is_one_line(cli) -> None:
    url = "postgresql+psycopg://nobody@127.0.0.1:1/none?connect_timeout=2"
    _one_line_error(*run(cli, "db", "info", "--url", url), "cannot open database")


def test_installed_entry_point_exit_status(tmp_path: Path) -> None:
    exe = Path(sys.executable).with_name("pecan-study")
    url = f"sqlite:///{tmp_path / 's.sqlite'}"
    ok = subprocess.run([str(exe), "participants", "add", "P1", "--study", "followup", "--url", url],
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0 and "pecan -> aprel" in ok.stdout, ok.stderr
    bad = subprocess.run([str(exe), "participants", "add", "P1", "--study", "followup", "--url", url],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 1 and bad.stderr == "error: participant code 'P1' already exists\n"
