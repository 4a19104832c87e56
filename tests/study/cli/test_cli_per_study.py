"""`pecan-study db export --study` and `report --study`: one study's rows only; unknown ids named."""

from __future__ import annotations

import csv
from pathlib import Path

from typer.testing import CliRunner

from db import enrollment, event_log, study_sessions
from db.models import utcnow
from db.session import init_db
from study.cli import app
from study.protocols import load_protocol


def _db(tmp_path: Path) -> str:
    url = f"sqlite:///{tmp_path / 'two.sqlite'}"
    engine = init_db(url)
    for sid, code in (("robot", "R01"), ("driving", "D01"), ("driving", "D02")):
        p = load_protocol(sid)
        enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
        reg = enrollment.register_participant(engine, code, sid, now=utcnow())
        study_sessions.record_consent(engine, reg.session_id, now=utcnow())
    event_log.log_event(engine, "console_login", now=utcnow())  # outside any session
    engine.dispose()
    return url


def _column(path: Path, name: str) -> list[str]:
    with path.open(newline="") as fh:
        return [row[name] for row in csv.DictReader(fh)]


def test_export_one_study(tmp_path: Path) -> None:
    url, out = _db(tmp_path), tmp_path / "out"
    result = CliRunner().invoke(app, ["db", "export", "--out", str(out), "--study", "driving", "--url", url])
    assert result.exit_code == 0, result.output
    assert sorted(_column(out / "participants.csv", "code")) == ["D01", "D02"]
    assert _column(out / "studies.csv", "id") == ["driving"]
    assert set(_column(out / "sessions.csv", "study_id")) == {"driving"}
    assert "console_login" not in _column(out / "events.csv", "kind")
    assert _column(out / "events.csv", "kind").count("consent_accepted") == 2
    every = tmp_path / "every"
    assert CliRunner().invoke(app, ["db", "export", "--out", str(every), "--url", url]).exit_code == 0
    assert sorted(_column(every / "participants.csv", "code")) == ["D01", "D02", "R01"]


def test_unknown_study_is_one_line_error(tmp_path: Path) -> None:
    url = _db(tmp_path)
    result = CliRunner().invoke(app, ["db", "export", "--out", str(tmp_path / "o"), "--study", "boat", "--url", url])
    assert result.exit_code == 1
    assert result.stderr.strip() == ("error: unknown study 'boat'; studies in the database: driving, robot")
    result = CliRunner().invoke(app, ["report", "--url", url, "--study", "boat", "--out", str(tmp_path / "r")])
    assert result.exit_code == 1 and "unknown study 'boat'" in result.stderr


def test_report_one_study(tmp_path: Path) -> None:
    url, out = _db(tmp_path), tmp_path / "rep"
    result = CliRunner().invoke(app, ["report", "--url", url, "--study", "robot", "--out", str(out)])
    assert result.exit_code == 0, result.output
    md = (out / "report.md").read_text()
    assert "study robot" in md and "| robot |" in md.replace("|robot|", "| robot |")
    assert "| driving |" not in md


def test_participants_reinstate_undoes_withdraw(tmp_path: Path) -> None:
    url = _db(tmp_path)
    assert CliRunner().invoke(app, ["participants", "withdraw", "D01", "--url", url]).exit_code == 0
    result = CliRunner().invoke(app, ["participants", "reinstate", "D01", "--url", url])
    assert result.exit_code == 0 and result.stdout.strip() == "reinstated D01 (1 session(s))"
    again = CliRunner().invoke(app, ["participants", "reinstate", "D01", "--url", url])
    assert again.exit_code == 1 and again.stderr.strip() == "error: participant 'D01' is not withdrawn"
