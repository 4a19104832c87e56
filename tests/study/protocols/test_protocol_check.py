"""Protocols as the experimenter's files (issue 33 item 4): an unknown key anywhere is an error
with a did-you-mean; `pecan-study protocol check PATH` checks a file fully (instrument scales and
items, tasks; FILL IN as warnings) and exits non-zero on an error; the protocols directory comes
from `--protocols DIR` / `$PECAN_STUDY_PROTOCOLS`; the car study speaks of the car."""

from __future__ import annotations

import shutil
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import pytest
import yaml
from typer.testing import CliRunner

import study.protocols as protocols
import surveys
from study.cli import app
from study.engine import planner
from study.protocols.check import check_file, instrument_problems
from study.protocols.schema import unknown_keys


def _cli(*args: object) -> tuple[int, str, str]:
    result = CliRunner().invoke(app, [str(a) for a in args])
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture()
def folder(tmp_path: Path, monkeypatch) -> Path:
    """A copy of the shipped protocols outside the package, named by $PECAN_STUDY_PROTOCOLS."""
    out = tmp_path / "my-protocols"
    out.mkdir()
    for p in protocols.PROTOCOL_DIR.glob("*.yaml"):
        shutil.copy(p, out / p.name)
    monkeypatch.setenv(protocols.PROTOCOLS_ENV, str(out))
    return out


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, (old, path)
    path.write_text(text.replace(old, new, 1))


def test_a_misspelled_top_level_key_is_refused_with_a_suggestion(folder: Path) -> None:
    # on main `attempt_limt: 30` loaded as a protocol without attempt limit
    _edit(folder / "driving.yaml", "attempt_limit: 30", "attempt_limt: 30")
    with pytest.raises(ValueError, match=r"field 'attempt_limt' is not a known field of a protocol; did you mean "
                                         r"'attempt_limit'\?"):
        protocols.load_protocol("driving")
    assert any("attempt_limt" in p for p in protocols.check_all_protocols())  # the app refuses to start


@pytest.mark.parametrize(
    ("study", "old", "new", "field", "suggestion"),
    [
        ("robot", "margin: 0.1", "margn: 0.1", "sampling.margn", "margin"),
        ("robot", "{task: place_cup, count: 1, preview: true}", "{task: place_cup, count: 1, previw: true}",
         r"targets\[1\].previw", "preview"),
        ("driving", "acquisition: mutual_information", "aquisition: mutual_information", "aprel.aquisition",
         "acquisition"),
        ("followup", "  minutes: 10", "  minuts: 10", "practice.minuts", "minutes"),
        ("robot", "  preferred: true", "  prefered: true", "final.prefered", "preferred"),
        ("driving", "  aprel: [easy,", "  aprle: [easy,", "questionnaire.aprle", "aprel"),
        ("driving", "interfaces: {pecan: square, aprel: queries}", "interfaces: {pecan: square, aprel: queries, apreL: queries}",
         "interfaces.apreL", "aprel"),
        ("robot", "  investigator:", "  investigater:", "consent.investigater", "investigator"),
    ],
)
def test_a_misspelled_key_at_any_level_is_refused(folder: Path, study, old, new, field, suggestion) -> None:
    _edit(folder / f"{study}.yaml", old, new)
    with pytest.raises(ValueError, match=rf"{study}.yaml: field '{field}' .*did you mean '{suggestion}'\?"):
        protocols.load_protocol(study)


@dataclass(frozen=True)
class Plan:
    alpha: float
    tests: tuple[str, ...] = ()


@dataclass(frozen=True)
class Top:
    name: str
    plan: Optional[Plan] = None


def test_known_keys_follow_the_schema_dataclasses() -> None:
    """A section added to the schema (a dataclass field) is accepted with its own keys checked."""
    assert list(unknown_keys({"name": "x", "plan": {"alpha": 0.05, "tests": []}}, Top)) == []
    (field, problem), = unknown_keys({"name": "x", "plan": {"alpha": 0.05, "test": []}}, Top)
    assert field == "plan.test" and "did you mean 'tests'?" in problem


def test_protocol_check_refuses_a_misspelled_key_naming_it(folder: Path) -> None:
    path = folder / "driving.yaml"
    _edit(path, "attempt_limit: 30", "attempt_limt: 30")
    _edit(path, "margin: 0.1", "margn: 0.1")
    code, out, err = _cli("protocol", "check", path)
    assert code == 1, (out, err)
    assert "field 'attempt_limt' is not a known field of a protocol; did you mean 'attempt_limit'?" in err
    assert "field 'sampling.margn'" in err and "did you mean 'margin'?" in err  # every unknown key at once
    assert "Traceback" not in out + err


def test_protocol_check_passes_a_good_file_with_fill_in_warnings(folder: Path) -> None:
    code, out, err = _cli("protocol", "check", folder / "robot.yaml")
    assert code == 0, (out, err)
    assert f"ok: {folder / 'robot.yaml'}" in out
    assert "warning: " in err and "'consent.ethics_board.approval' still starts with FILL IN" in err
    assert "error:" not in err


def test_protocol_check_of_a_folder_reports_each_file(folder: Path) -> None:
    _edit(folder / "followup.yaml", "tasks: [highway, intersection]", "tasks: [highway, intersectoin]")
    code, out, err = _cli("protocol", "check", folder)
    assert code == 1
    assert "followup.yaml: field 'tasks'" in err and "did you mean 'intersection'?" in err
    assert f"ok: {folder / 'robot.yaml'}" in out and f"ok: {folder / 'driving.yaml'}" in out
    assert "1 of 3 protocol file(s) have errors" in err


def test_protocol_check_checks_the_questionnaire_against_the_instrument(folder: Path) -> None:
    path = folder / "robot.yaml"
    # on main a misspelled scale failed only when a participant reached the questionnaire
    _edit(path, "pecan: [easy, intuitive,", "pecan: [easy, intuitve,")
    code, _, err = _cli("protocol", "check", path)
    assert code == 1 and "'questionnaire.pecan' lists the scale 'intuitve'" in err and "did you mean 'intuitive'?" in err
    with pytest.raises(ValueError, match="intuitve"):  # and at load, so at session open and app start
        protocols.load_protocol("robot")
    _edit(path, "pecan: [easy, intuitve,", "pecan: [easy, learn, intuitive,")
    code, _, err = _cli("protocol", "check", path)
    assert code == 1 and "but the instrument" in err and "asks" in err


def test_a_new_study_must_be_in_the_instrument(folder: Path) -> None:
    data = yaml.safe_load((folder / "robot.yaml").read_text())
    data["id"] = "mystudy"
    (folder / "mystudy.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    report = check_file(folder / "mystudy.yaml")
    assert report.errors and "has no study 'mystudy' under 'studies'" in report.errors[0]


def test_item_placeholders_need_a_word_of_the_domain(tmp_path: Path) -> None:
    text = surveys.DEFAULT_PATH.read_text().replace("the {agent} did after", "the {pilot} did after")
    (tmp_path / "instrument.yaml").write_text(text)
    inst = surveys.load_instrument(tmp_path / "instrument.yaml")
    problems = instrument_problems(protocols.load_protocol("robot"), inst)
    assert problems and "item 'intuitive_neg_1' uses {pilot}" in problems[0]


def test_the_protocols_directory_comes_from_the_option_or_the_variable(folder: Path, monkeypatch) -> None:
    (folder / "robot.yaml").unlink()
    assert protocols.available_protocols() == ["driving", "followup"]
    assert protocols.load_protocol("driving").path == folder.resolve() / "driving.yaml"
    _edit(folder / "driving.yaml", 'title: "Study 2: driving, PECAN vs APReL"', 'title: "My driving study"')
    assert protocols.load_protocol("driving").title == "My driving study"
    monkeypatch.delenv(protocols.PROTOCOLS_ENV)
    assert protocols.available_protocols() == ["driving", "followup", "robot"]  # the shipped ones
    # `--protocols DIR` names the folder for the command (and sets the variable for the app it starts)
    _edit(folder / "followup.yaml", "attempt_limit: 10", "attempt_limt: 10")
    code, out, err = _cli("--protocols", folder, "protocol", "check")
    assert code == 1 and "followup.yaml: field 'attempt_limt'" in err and "driving.yaml" in out
    monkeypatch.setenv(protocols.PROTOCOLS_ENV, str(folder / "nope"))
    assert "not a directory" in protocols.check_all_protocols()[0]


def _questionnaire_items(study: str) -> list[str]:
    protocol = protocols.load_protocol(study)
    state = types.SimpleNamespace(condition_order=protocol.conditions)
    step = planner._questionnaire_step(state, protocol, surveys.load_instrument(), 0, protocol.conditions[0])
    return [text for _, text, _ in step.items]


def test_the_car_studies_speak_of_the_car() -> None:
    from study.app.pages_fixed import instruction

    for study in ("driving", "followup"):
        items = _questionnaire_items(study)
        assert len(items) == 24 and not any("robot" in t.lower() for t in items), items
        assert "It was easy to get the car to do what I wanted with this interface." in items
        assert "I would recommend this interface to a friend who has a car." in items
        domain = protocols.load_protocol(study).study_domain
        assert "the car performs it" in instruction(domain, "square") and "robot" not in instruction(domain, "square")
    robot = _questionnaire_items("robot")  # the robot study's wording is unchanged
    assert "It was easy to get the robot to do what I wanted with this interface." in robot
    assert not any("{" in t for t in robot)
    assert "the robot performs it" in instruction(protocols.load_protocol("robot").study_domain, "square")
