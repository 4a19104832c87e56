"""Protocol files validated at load (issue 19 D10): YAML errors with file, line and column in the
loader, the CLI, the engine and at app start; every number finite."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import study.protocols as protocols
from db import enrollment
from db.models import utcnow
from db.session import init_db
from study.engine import EngineError, SessionEngine


@pytest.fixture()
def protocol_dir(tmp_path: Path, monkeypatch) -> Path:
    """A copy of the shipped protocols that the loader reads instead."""
    folder = tmp_path / "protocols"
    folder.mkdir()
    for p in protocols.PROTOCOL_DIR.glob("*.yaml"):
        shutil.copy(p, folder / p.name)
    monkeypatch.setattr(protocols, "PROTOCOL_DIR", folder)
    return folder


def _edit(folder: Path, study: str, old: str, new: str) -> None:
    path = folder / f"{study}.yaml"
    text = path.read_text()
    assert old in text, f"{old!r} not in {path}"
    path.write_text(text.replace(old, new, 1))


def _line_of(folder: Path, study: str, needle: str) -> int:
    lines = (folder / f"{study}.yaml").read_text().splitlines()
    return next(i for i, line in enumerate(lines, start=1) if needle in line)


def test_syntax_error_names_file_line_and_column(protocol_dir: Path) -> None:
    _edit(protocol_dir, "driving", "tolerance: [15.0, 5.0]", "tolerance: [15.0, 5.0")
    with pytest.raises(ValueError, match=r"driving\.yaml line \d+ column \d+: ") as err:
        protocols.load_protocol("driving")
    assert "\n" not in str(err.value)


def test_bad_indentation_points_at_its_line(protocol_dir: Path) -> None:
    _edit(protocol_dir, "robot", "attempt_limit:", "  attempt_limit:")
    line = _line_of(protocol_dir, "robot", "  attempt_limit:")
    with pytest.raises(ValueError, match=rf"robot\.yaml line {line} column \d+"):
        protocols.load_protocol("robot")


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("tolerance: [15.0, 5.0]", "tolerance: [.nan, 5]", r"tolerance\[0\]"),
        ("tolerance: [15.0, 5.0]", "tolerance: [15.0, .inf]", r"tolerance\[1\]"),
        ("tolerance: [15.0, 5.0]", "tolerance: [15.0, -.inf]", r"tolerance\[1\]"),
        ("margin: ", "margin: .nan  # ", "sampling.margin"),
        ("min_distance_from_demos: ", "min_distance_from_demos: .inf  # ", "sampling.min_distance_from_demos"),
    ],
)
def test_every_number_must_be_finite(protocol_dir: Path, old: str, new: str, field: str) -> None:
    _edit(protocol_dir, "driving", old, new)
    with pytest.raises(ValueError, match=rf"driving\.yaml: field '{field}' must be a finite number"):
        protocols.load_protocol("driving")


def test_tolerance_must_list_numbers(protocol_dir: Path) -> None:
    _edit(protocol_dir, "driving", "tolerance: [15.0, 5.0]", "tolerance: [fifteen, 5.0]")
    with pytest.raises(ValueError, match=r"driving\.yaml: field 'tolerance' must list numbers"):
        protocols.load_protocol("driving")


def test_repeated_key_is_refused_with_both_lines(protocol_dir: Path) -> None:
    path = protocol_dir / "robot.yaml"
    path.write_text(path.read_text() + "attempt_limit: 99\n")
    first = _line_of(protocol_dir, "robot", "attempt_limit:")
    with pytest.raises(ValueError, match=rf"key 'attempt_limit' appears twice \(first on line {first}\)"):
        protocols.load_protocol("robot")


def test_not_utf8_is_named(protocol_dir: Path) -> None:
    (protocol_dir / "robot.yaml").write_bytes(b"id: robot\n\xff\xfe\n")
    with pytest.raises(ValueError, match=r"robot\.yaml: not UTF-8 text"):
        protocols.load_protocol("robot")


def test_cli_shows_the_yaml_error_on_one_line(run, one_line_error, protocol_dir: Path, tmp_path: Path) -> None:
    _edit(protocol_dir, "driving", "tolerance: [15.0, 5.0]", "tolerance: [15.0, 5.0")
    url = f"sqlite:///{tmp_path / 'x.sqlite'}"
    one_line_error(run("participants", "add", "P01", "--study", "driving", "--url", url), "driving.yaml line ")
    assert not (tmp_path / "x.sqlite").exists()


def test_engine_refuses_a_broken_protocol_with_its_error_type(protocol_dir: Path, tmp_path: Path) -> None:
    engine = init_db(f"sqlite:///{tmp_path / 'e.sqlite'}")
    enrollment.ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"], now=utcnow())
    reg = enrollment.register_participant(engine, "P01", "driving", now=utcnow())
    _edit(protocol_dir, "driving", "tolerance: [15.0, 5.0]", "tolerance: [.nan, 5]")
    with pytest.raises(EngineError, match="tolerance"):
        SessionEngine.open(engine, reg.token)
    _edit(protocol_dir, "driving", "tolerance: [.nan, 5]", "tolerance: [15.0, 5.0")
    with pytest.raises(EngineError, match=r"line \d+ column \d+"):
        SessionEngine.open(engine, reg.token)
    engine.dispose()


def test_app_start_refuses_a_broken_protocol(protocol_dir: Path, monkeypatch, capsys) -> None:
    from study.app import auth

    monkeypatch.setenv("PECAN_STUDY_ADMIN_PASSWORD", "long-enough-password")
    assert auth.startup_problems() == []
    _edit(protocol_dir, "followup", "tolerance: [15.0, 5.0]", "tolerance: [.nan, 5.0]")
    assert auth.main() == 1
    err = capsys.readouterr().err
    assert "followup.yaml: field 'tolerance[0]' must be a finite number" in err


def test_shipped_protocols_are_valid() -> None:
    assert protocols.check_all_protocols() == []
