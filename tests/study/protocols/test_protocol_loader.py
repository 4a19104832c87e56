"""The protocol files parse into typed Protocols; bad files fail naming the file and the field."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from study.protocols import PROTOCOL_DIR, available_protocols, load_protocol, load_protocol_data
from study.protocols.schema import parse_protocol


def test_shipped_protocols_match_the_studies() -> None:
    assert available_protocols() == ["driving", "followup", "robot"]
    robot = load_protocol("robot")
    assert robot.conditions == ("pecan", "segma") and robot.attempt_limit == 3
    assert [(t.task, t.count, t.preview) for t in robot.targets] == [
        ("handover_plate", 1, True), ("place_cup", 1, True), ("pour_coffee", 2, False)]
    assert robot.tolerance == (3.0,) and robot.practice is None
    driving = load_protocol("driving")
    assert driving.tolerance == (15.0, 5.0) and driving.n_targets == 1
    assert driving.attempt_limit == 30 and "learn" in driving.questionnaire["aprel"]
    follow = load_protocol("followup")
    assert follow.n_targets == 4 and follow.attempt_limit == 10
    assert follow.practice is not None and follow.practice.seconds == 600 and follow.practice.skippable
    assert follow.aprel is not None and follow.aprel.query_task == "highway"
    assert follow.aprel.features == "quadratic"  # interior targets reachable (study.preference)


def test_unknown_protocol_lists_valid_ids() -> None:
    with pytest.raises(ValueError, match="unknown study 'nope'.*driving, followup, robot"):
        load_protocol("nope")


def _raw(study: str) -> dict:
    return yaml.safe_load((PROTOCOL_DIR / f"{study}.yaml").read_text())


@pytest.mark.parametrize(
    "study, edit, field",
    [
        ("robot", lambda d: d.update(attempt_limit=0), "attempt_limit"),
        ("robot", lambda d: d.update(tolerance=[3.0, 1.0]), "tolerance"),
        ("robot", lambda d: d["targets"][2].update(task="fly"), r"targets\[2\].task"),
        ("robot", lambda d: d["targets"][0].pop("count"), r"targets\[0\].count"),
        ("driving", lambda d: d["aprel"].update(acquisition="guess"), "aprel.acquisition"),
        ("driving", lambda d: d["aprel"].update(features="cubic"), "aprel.features"),
        ("driving", lambda d: d.pop("aprel"), "aprel"),
        ("followup", lambda d: d["practice"].update(minutes="ten"), "practice.minutes"),
        ("followup", lambda d: d.update(domain="boat"), "domain"),
        ("followup", lambda d: d["interfaces"].update(pecan="dial"), "interfaces.pecan"),
    ],
)
def test_bad_field_is_named(study, edit, field) -> None:
    data = _raw(study)
    edit(data)
    path = PROTOCOL_DIR / f"{study}.yaml"
    with pytest.raises(ValueError, match=rf"{study}.yaml: field '{field}'"):
        parse_protocol(path, data)


def test_raw_data_keeps_id_title_conditions() -> None:
    for study in available_protocols():
        data = load_protocol_data(study)
        assert data["id"] == study and data["title"] and len(data["conditions"]) == 2


def test_id_must_match_file(tmp_path: Path) -> None:
    data = _raw("robot")
    with pytest.raises(ValueError, match="field 'id'"):
        parse_protocol(tmp_path / "other.yaml", data)


def test_questionnaire_scales_exist_in_the_instrument() -> None:
    import surveys

    inst = surveys.load_instrument()
    for study in available_protocols():
        p = load_protocol(study)
        for method, scales in p.questionnaire.items():
            assert set(scales) == set(inst.studies[study]), (study, method)
            assert all(s in inst.scales for s in scales)


def _texts_edit(edit):
    data = _raw("driving")
    edit(data)
    return data


@pytest.mark.parametrize(
    "edit, field, problem",
    [
        (lambda d: d.pop("consent"), "consent", "is missing"),
        (lambda d: d["consent"].update(text="  "), "consent.text", "non-empty text"),
        (lambda d: d["consent"]["investigator"].update(email="not an address"), "consent.investigator.email",
         "must be an e-mail address"),
        (lambda d: d["consent"]["ethics_board"].pop("approval"), "consent.ethics_board.approval", "non-empty text"),
        (lambda d: d["consent"].update(ethics="x"), "consent.ethics", "is not a known field"),
        (lambda d: d.pop("debrief"), "debrief", "is missing"),
        (lambda d: d.update(completion={"redirect_url": "javascript:alert(1)"}), "completion.redirect_url",
         "http\\(s\\) address"),
        (lambda d: d.update(completion={"code": "has space"}), "completion.code", "letters, digits"),
        (lambda d: d.update(completion={}), "completion", "code and/or a redirect_url"),
    ],
)
def test_bad_participant_texts_are_named(edit, field, problem) -> None:
    with pytest.raises(ValueError, match=rf"driving.yaml: field '{field}' .*{problem}"):
        parse_protocol(PROTOCOL_DIR / "driving.yaml", _texts_edit(edit))


def test_participant_texts_parse_with_contacts_and_completion() -> None:
    def fill(d):
        d["consent"]["investigator"] = {"name": "Dr A. Researcher", "email": "a@lab.example", "phone": "+1 555 0100"}
        d["consent"]["ethics_board"] = {"name": "University IRB", "approval": "IRB-2026-117", "email": "irb@uni.example"}
        d["completion"] = {"code": "C1A2B3", "redirect_url": "https://app.prolific.com/submissions/complete?cc=C1A2B3"}

    texts = parse_protocol(PROTOCOL_DIR / "driving.yaml", _texts_edit(fill)).texts
    assert texts.unfilled == ()
    assert texts.contacts_markdown() == ("**Investigator:** Dr A. Researcher, a@lab.example, +1 555 0100  \n"
                                         "**Ethics board:** University IRB, irb@uni.example (approval number IRB-2026-117)")
    assert texts.completion.code == "C1A2B3" and texts.completion.redirect_url.startswith("https://")
    assert texts.decline.startswith("You chose not to take part")


def test_shipped_files_have_their_placeholders_listed() -> None:
    for study in available_protocols():
        texts = load_protocol(study).texts
        assert texts.consent and texts.debrief and texts.completion is None
        assert "consent.ethics_board.approval" in texts.unfilled and "consent.text" not in texts.unfilled
