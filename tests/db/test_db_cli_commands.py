"""`pecan-study db ...` and `participants ...`: output, exit status, one-line errors, no partial writes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from db import recording
from db.models import utcnow
from db.values import NewTarget
from db.export import load_csv_export, read_tables
from db.study_sessions import list_sessions
from db.session import head_revision, init_db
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
    assert code == 0 and f"schema version {head_revision()}" in out
    outs = []
    for c in ("P01", "P02", "P03"):
        code, out, err = run(cli, "participants", "add", c, "--study", "driving", "--url", db_url)
        assert code == 0, err
        outs.append(out)
    assert "condition order 0: pecan -> aprel" in outs[0]
    # the link to send, from the token printed above it (base: PECAN_STUDY_BASE_URL's default)
    token = next(x for x in outs[0].splitlines() if x.startswith("resume token: ")).split(": ")[1]
    assert f"participant link: http://localhost:8501/?token={token}" in outs[0]
    assert "condition order 1: aprel -> pecan" in outs[1]
    assert "condition order 0: pecan -> aprel" in outs[2]
    code, out, _ = run(cli, "participants", "withdraw", "P01", "--url", db_url)
    assert code == 0
    code, out, _ = run(cli, "participants", "add", "P04", "--study", "driving", "--url", db_url)
    assert "condition order 0" in out  # rebalanced after the withdrawal
    code, out, _ = run(cli, "participants", "list", "--url", db_url)
    assert code == 0
    lines = out.strip().splitlines()
    assert lines[0].split()[:3] == ["code", "study", "#"] and len(lines) == 6
    assert "withdrawn" in lines[1] and lines[1].startswith("P01")
    # links are shown once: the database keeps only their tokens' keyed hashes
    assert "?token=" not in out and token not in out and "participants reissue CODE" in lines[-1]
    code, out, _ = run(cli, "db", "info", "--url", db_url)
    assert code == 0 and f"schema version: {head_revision()} (latest)" in out
    counts = dict(line.split() for line in out.splitlines() if line.startswith("  "))
    assert counts["participants"] == "4" and counts["sessions"] == "4" and counts["studies"] == "1"
    code, out, _ = run(cli, "db", "export", "--out", str(tmp_path / "exp"), "--url", db_url)
    assert code == 0 and "wrote 18 files" in out and "trials.csv" in out  # 13 tables + dictionary + 4 analysis files
    assert list(load_csv_export(tmp_path / "exp")["participants"]["code"]) == ["P01", "P02", "P03", "P04"]


def test_url_defaults_to_env(cli, tmp_path: Path, monkeypatch) -> None:
    url = f"sqlite:///{tmp_path / 'env.sqlite'}"
    monkeypatch.setenv("PECAN_STUDY_DB_URL", url)
    assert run(cli, "participants", "add", "E01", "--study", "robot")[0] == 0
    assert [s.code for s in list_sessions(init_db(url))] == ["E01"]


def test_default_sqlite_file_lives_under_data(cli, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.delenv("PECAN_STUDY_DB_URL", raising=False)
    monkeypatch.chdir(tmp_path)
    assert run(cli, "db", "init")[0] == 0
    assert (tmp_path / "data" / "study.sqlite").is_file()


def test_duplicate_code_fails_without_writing(cli, sqlite_url: str) -> None:
    assert run(cli, "participants", "add", "P01", "--study", "robot", "--url", sqlite_url)[0] == 0
    _one_line_error(*run(cli, "participants", "add", "P01", "--study", "robot", "--url", sqlite_url),
                    "participant code 'P01' already exists")
    assert len(list_sessions(init_db(sqlite_url))) == 1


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


def _enrolled(cli, url: str) -> None:
    assert run(cli, "participants", "add", "P01", "--study", "driving", "--url", url)[0] == 0


def test_answers_are_stored_with_scales(cli, db_url: str) -> None:
    _enrolled(cli, db_url)
    code, out, err = run(cli, "participants", "answers", "P01", "easy_pos_1=5", "easy_neg_1=2",
                         "--study", "driving", "--method", "pecan", "--url", db_url)
    assert code == 0 and "saved 2 answer(s)" in out, err
    frame = read_tables(db_url)["questionnaire_answers"]
    assert dict(zip(frame["item_id"], frame["value"])) == {"easy_pos_1": 5, "easy_neg_1": 2}
    assert set(frame["scale"]) == {"easy"}


@pytest.mark.parametrize(
    ("pairs", "needle"),
    [
        (["easy_pos_1=5", "easy_neg_1=8"], "'easy_neg_1' is 8, outside the Likert range 1-7"),
        (["easy_pos_1=0"], "outside the Likert range 1-7"),
        (["easy_pos_1=five"], "must be an integer 1-7, got 'five'"),
        (["easy_pos_1"], "is not ITEM=VALUE"),
        (["not_an_item=3"], "not asked in study 'driving': not_an_item; valid items: easy_pos_1"),
    ],
)
def test_bad_answers_write_nothing(cli, sqlite_url: str, pairs: list[str], needle: str) -> None:
    _enrolled(cli, sqlite_url)
    _one_line_error(*run(cli, "participants", "answers", "P01", *pairs, "--study", "driving",
                         "--method", "pecan", "--url", sqlite_url), needle)
    assert read_tables(sqlite_url)["questionnaire_answers"].empty


def test_answers_for_unknown_participant_or_method(cli, sqlite_url: str) -> None:
    _enrolled(cli, sqlite_url)
    base = ["--study", "driving", "--url", sqlite_url, "easy_pos_1=3"]
    _one_line_error(*run(cli, "participants", "answers", "P99", "--method", "pecan", *base),
                    "unknown participant code 'P99'")
    _one_line_error(*run(cli, "participants", "answers", "P01", "--method", "segma", *base),
                    "'segma' is not a condition of P01")


def _target(url: str) -> int:
    engine = init_db(url)
    sid = list_sessions(engine)[0].id
    block = recording.start_block(engine, sid, "pecan", 0, "test", now=utcnow())
    tid = recording.add_target(engine, block, NewTarget(index=0, task=None, style=(70.0, 20.0), tolerance=(15.0, 5.0),
                                                   limit=None, preview_allowed=False), now=utcnow())
    engine.dispose()
    return tid


def test_add_attempt_numbers_after_the_others(cli, db_url: str) -> None:
    _enrolled(cli, db_url)
    tid = _target(db_url)
    code, out, err = run(cli, "db", "add-attempt", str(tid), "--kind", "click",
                         "--latent", "0.25,-0.5", "--failure", "--url", db_url)
    assert code == 0 and f"recorded attempt 1 on target {tid}" in out, err
    code, out, err = run(cli, "db", "add-attempt", str(tid), "--kind", "query", "--query", "3,140",
                         "--choice", "1", "--url", db_url)
    assert code == 0 and f"recorded attempt 2 on target {tid}" in out, err
    # a successful attempt ends its target (the target-ending rule of db applies to hand entries too)
    code, out, err = run(cli, "db", "add-attempt", str(tid), "--kind", "click",
                         "--latent", "0.5,0.5", "--success", "--url", db_url)
    assert code == 0 and f"recorded attempt 3 on target {tid}" in out, err
    tables = read_tables(db_url)
    attempts = tables["attempts"]
    assert list(attempts["number"]) == [1, 2, 3] and attempts["latent_2"].iloc[0] == -0.5
    assert (attempts["query_a"].iloc[1], attempts["query_b"].iloc[1]) == (3, 140)
    assert tables["targets"]["status"].iloc[0] == "succeeded"


def test_attempt_on_finished_or_unknown_target_fails(cli, db_url: str) -> None:
    _enrolled(cli, db_url)
    tid = _target(db_url)
    engine = init_db(db_url)
    recording.finish_target(engine, tid, "succeeded", now=utcnow())
    engine.dispose()
    args = ["--kind", "click", "--latent", "0.1,0.1", "--url", db_url]
    _one_line_error(*run(cli, "db", "add-attempt", str(tid), *args),
                    f"target {tid} is already finished (succeeded)")
    _one_line_error(*run(cli, "db", "add-attempt", "4242", *args), "unknown target id 4242")
    _one_line_error(*run(cli, "db", "add-attempt", str(tid), "--kind", "click", "--latent",
                         "0.1,zz", "--url", db_url), "--latent must be numbers")
    assert read_tables(db_url)["attempts"].empty


def test_newer_schema_version_is_refused_on_both_backends(cli, db_url: str) -> None:
    """Issue 19 D8 (every command: tests/reliability/test_reliability_schema.py)."""
    from sqlalchemy import text

    _enrolled(cli, db_url)
    engine = init_db(db_url)
    with engine.begin() as conn:
        conn.execute(text("UPDATE alembic_version SET version_num = '0999_newer'"))
    engine.dispose()
    for command in (["db", "info"], ["db", "init"], ["participants", "list"]):
        _one_line_error(*run(cli, *command, "--url", db_url),
                        "this database was made by a newer version (revision 0999_newer)")


def test_delete_removes_rows_and_models(cli, db_url: str, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path / "models"))
    _enrolled(cli, db_url)
    (tmp_path / "models" / "robot" / "P01").mkdir(parents=True)
    (tmp_path / "models" / "robot" / "P01" / "pecan.pt").write_bytes(b"x")
    code, out, err = run(cli, "participants", "delete", "P01", "--yes", "--url", db_url)
    assert code == 0 and "deleted P01: database rows and 1 file(s)/folder(s)" in out, err
    assert not (tmp_path / "models" / "robot" / "P01").exists()
    assert read_tables(db_url)["participants"].empty


def test_links_use_the_base_url_variable(cli, sqlite_url: str, monkeypatch) -> None:
    monkeypatch.setenv("PECAN_STUDY_BASE_URL", "https://study.example.org/pecan/")
    code, out, err = run(cli, "participants", "add", "L01", "--study", "robot", "--url", sqlite_url)
    assert code == 0, err
    token = next(x for x in out.splitlines() if x.startswith("resume token: ")).split(": ")[1]
    assert f"participant link: https://study.example.org/pecan/?token={token}" in out
    code, out, err = run(cli, "participants", "reissue", "L01", "--url", sqlite_url)
    assert code == 0, err
    new = out.strip().splitlines()[-1]
    assert new.startswith("participant link: https://study.example.org/pecan/?token=") and token not in new


def _full_cli() -> typer.Typer:
    from study.cli import app

    return app


def test_report_and_pilot_take_url_and_keep_db_as_a_hidden_alias(tmp_path: Path) -> None:
    app = _full_cli()
    for command in ("report", "pilot"):
        code, out, _ = run(app, command, "--help")
        assert code == 0 and "--url" in out and "--db" not in out  # the alias works but is not advertised
    bad = f"sqlite:///{tmp_path / 'a.sqlite'}"
    code, out, err = run(app, "report", "--url", bad, "--db", f"sqlite:///{tmp_path / 'b.sqlite'}")
    _one_line_error(code, out, err, "name different databases; pass only --url")
    # the deprecated spelling still reaches the command, with a warning naming --url
    code, out, err = run(app, "pilot", "--protocol", "robot", "--db", "nonsense://", "--no-report")
    assert code != 0 and "warning: --db is deprecated; use --url" in err and "database" in err.splitlines()[-1]


def test_help_names_the_app_command_which_runs_the_start_script(monkeypatch) -> None:
    import os

    from study.cli import app_cmd

    app = _full_cli()
    code, out, _ = run(app, "--help")
    assert code == 0 and "pecan-study app" in out and "make app" in out
    calls = []
    monkeypatch.setattr(os, "execvpe", lambda prog, args, env: calls.append((prog, args, env)))
    code, _, err = run(app, "app", "--port", "8600")
    assert code == 0, err
    (prog, args, env), = calls
    assert args == ["bash", str(app_cmd.RUN_APP)] and app_cmd.RUN_APP.is_file()
    assert env["PORT"] == "8600" and env["PY"]
    _one_line_error(*run(app, "app", "--port", "70000"), "--port must be 1-65535")
