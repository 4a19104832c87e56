"""`pecan-study pilot` from the command line: summary JSON, report, and one-line errors with exit ≠ 0."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from study.cli import app
from study_fakes import app_resources


@pytest.fixture()
def fake_models(monkeypatch):
    """The pilot's default resources are the tests' small fakes (one set per protocol run)."""
    from study.simulated import pilot

    cache = {}
    monkeypatch.setattr(pilot, "default_resources",
                        lambda protocol, code: cache.setdefault(protocol.id, app_resources(protocol, code)))


def _run(*args: str):
    return CliRunner().invoke(app, ["pilot", *args])


def _summary_ok(path: Path, methods: set[str]) -> None:
    data = json.loads(path.read_text())
    assert set(data) == methods
    for method in data.values():
        assert set(method) == {"attempts", "style_error", "success_rate"}
        assert all({"mean", "se"} <= set(v) for v in method.values())


def test_pilot_writes_the_summary(tmp_path: Path, fake_models) -> None:
    summary = tmp_path / "out" / "summary.json"
    r = _run("--protocol", "robot", "--participants", "2", "--seed", "3", "--url", f"sqlite:///{tmp_path / 'p.sqlite'}",
             "--summary", str(summary), "--no-report", "--perception-noise", "0.03", "--participant-model", "careful")
    assert r.exit_code == 0, r.output
    assert "2 simulated participants of robot" in r.output and "pecan: attempts" in r.output
    _summary_ok(summary, {"pecan", "segma"})


@pytest.mark.slow
def test_pilot_writes_the_report(tmp_path: Path, fake_models) -> None:
    summary, reports = tmp_path / "summary.json", tmp_path / "reports"
    r = _run("--protocol", "followup", "--participants", "2", "--url", f"sqlite:///{tmp_path / 'p.sqlite'}",
             "--summary", str(summary), "--report-dir", str(reports))
    assert r.exit_code == 0, r.output
    _summary_ok(summary, {"pecan", "aprel"})
    html = (reports / "report.html").read_text()
    assert (reports / "report.md").is_file() and "followup" in html


def test_default_database_is_a_separate_pilot_file(tmp_path: Path, fake_models, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    r = _run("--protocol", "robot", "--participants", "1", "--seed", "7", "--no-report")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "data" / "pilot-robot-7.sqlite").is_file()
    assert not (tmp_path / "data" / "study.sqlite").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--protocol", "nope"], "unknown study 'nope'"),
        (["--protocol", "robot", "--participant-model", "genius"], "unknown participant model 'genius'; valid models: typical"),
        (["--protocol", "robot", "--perception-noise", "-1"], "perception_noise must be a finite number >= 0"),
        (["--protocol", "robot", "--rationality", "0"], "rationality must be a finite number > 0"),
        (["--protocol", "robot", "--participants", "0"], "number of participants must be an integer >= 1"),
        (["--protocol", "robot", "--url", "nonsense://"], "database"),
    ],
)
def test_bad_input_is_a_one_line_error(tmp_path: Path, fake_models, monkeypatch, args: list[str], message: str) -> None:
    monkeypatch.chdir(tmp_path)
    r = _run(*args, "--no-report")
    assert r.exit_code != 0
    assert message in r.output, r.output
    assert "Traceback" not in r.output


def test_live_database_needs_allow_live(tmp_path: Path, fake_models, monkeypatch) -> None:
    live = f"sqlite:///{tmp_path / 'study.sqlite'}"
    monkeypatch.setenv("PECAN_STUDY_DB_URL", live)
    r = _run("--protocol", "robot", "--participants", "1", "--url", live, "--no-report")
    assert r.exit_code != 0 and "live study database" in r.output and "--allow-live" in r.output
    r = _run("--protocol", "robot", "--participants", "1", "--url", live, "--no-report", "--allow-live")
    assert r.exit_code == 0, r.output
