"""The shipped instrument, its loader's validation, answer validation and scoring."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from surveys import InstrumentError, load_instrument, score, validate_answers
from surveys.instrument import DEFAULT_PATH

SCALES = ["easy", "intuitive", "accurate", "easy_without_visuals", "prefer", "learn"]


@pytest.fixture(scope="module")
def inst():
    return load_instrument()


def _write(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def _raw() -> dict:
    return yaml.safe_load(DEFAULT_PATH.read_text(encoding="utf-8"))


def test_shipped_instrument_has_every_scale_with_both_wordings(inst) -> None:
    assert list(inst.scales) == SCALES
    assert inst.scales["easy_without_visuals"].label == "Easy without visuals"
    for scale in inst.scales.values():
        flags = {item.reverse for item in scale.items}
        assert flags == {True, False}, scale.id
    assert inst.anchors[1] == "Strongly disagree" and inst.anchors[7] == "Strongly agree"


def test_learn_is_asked_only_in_the_driving_studies(inst) -> None:
    def scales(study):
        return {i.scale for i in inst.items_for(study, "pecan")}

    assert "learn" not in scales("robot")
    assert "learn" in scales("driving") and "learn" in scales("followup")
    assert scales("robot") == set(SCALES) - {"learn"}


def test_items_mention_the_interface_or_what_is_taught(inst) -> None:
    for item in inst.items.values():
        assert "interface" in item.text or "{agent}" in item.text, item.id


def test_final_question_choices_are_the_methods(inst) -> None:
    q = inst.final_question_for("driving", ["pecan", "aprel"])
    assert q.id == "preferred_method" and q.choices == ("pecan", "aprel")
    with pytest.raises(ValueError, match="2\\+ distinct methods"):
        inst.final_question_for("driving", ["pecan"])
    assert [q.id for q in inst.open_questions_for("robot", "segma")] == ["liked", "disliked"]


def test_unknown_study_is_named(inst) -> None:
    with pytest.raises(ValueError, match="unknown study 'kitchen'.*driving, followup, robot"):
        inst.items_for("kitchen", "pecan")


def test_unknown_key_names_the_file_and_key(tmp_path) -> None:
    data = _raw()
    data["scales"]["easy"]["items"][0]["revers"] = True
    path = _write(tmp_path, data)
    with pytest.raises(InstrumentError, match=r"bad\.yaml: unknown key\(s\) \['revers'\]"):
        load_instrument(path)


def test_duplicate_item_id_is_rejected(tmp_path) -> None:
    data = _raw()
    data["scales"]["prefer"]["items"][0]["id"] = "easy_pos_1"
    with pytest.raises(InstrumentError, match="duplicate item id 'easy_pos_1'.*'easy'.*'prefer'"):
        load_instrument(_write(tmp_path, data))


def test_scale_without_negative_item_is_rejected(tmp_path) -> None:
    data = _raw()
    for item in data["scales"]["accurate"]["items"]:
        item["reverse"] = False
    with pytest.raises(InstrumentError, match="bad.yaml: scale 'accurate' needs both"):
        load_instrument(_write(tmp_path, data))


def test_study_with_unknown_scale_and_bad_anchors_are_rejected(tmp_path) -> None:
    data = _raw()
    data["studies"]["robot"]["scales"].append("fun")
    with pytest.raises(InstrumentError, match="study 'robot' lists unknown scale"):
        load_instrument(_write(tmp_path, data))
    data = _raw()
    del data["anchors"][7]
    with pytest.raises(InstrumentError, match="anchors must label exactly the points 1..7"):
        load_instrument(_write(tmp_path, data))


def test_missing_file_and_bad_yaml(tmp_path) -> None:
    with pytest.raises(InstrumentError, match="not found"):
        load_instrument(tmp_path / "nope.yaml")
    bad = tmp_path / "broken.yaml"
    bad.write_text("scales: [unclosed", encoding="utf-8")
    with pytest.raises(InstrumentError, match="broken.yaml: not valid YAML"):
        load_instrument(bad)


def _complete(inst, study: str, value: int = 4) -> dict[str, int]:
    return {item.id: value for item in inst.items_for(study, "pecan")}


def test_validate_answers_accepts_complete_integer_answers(inst) -> None:
    validate_answers(inst, "robot", _complete(inst, "robot"))


def test_validate_answers_names_missing_invalid_and_unknown(inst) -> None:
    answers = _complete(inst, "robot")
    del answers["easy_neg_2"]
    answers["prefer_pos_1"] = 8
    answers["accurate_pos_2"] = 3.5
    answers["intuitive_pos_1"] = True
    answers["learn_pos_1"] = 5  # not asked in the robot study
    with pytest.raises(ValueError) as err:
        validate_answers(inst, "robot", answers)
    msg = str(err.value)
    assert "missing item(s): easy_neg_2" in msg
    assert "prefer_pos_1=8" in msg and "accurate_pos_2=3.5" in msg and "intuitive_pos_1=True" in msg
    assert "not asked in study 'robot': learn_pos_1" in msg


def test_score_reverses_negative_items(inst) -> None:
    # easy: positives 7 and 6, negatives 1 and 2 -> (7 + 6 + (8-1) + (8-2)) / 4 = 6.5
    answers = {"easy_pos_1": 7, "easy_pos_2": 6, "easy_neg_1": 1, "easy_neg_2": 2}
    assert score(inst, answers) == {"easy": 6.5}
    # all 4s stay 4 whatever the direction
    full = score(inst, _complete(inst, "driving"))
    assert full == {s: 4.0 for s in SCALES}


def test_score_rejects_partial_scale_and_unknown_item(inst) -> None:
    with pytest.raises(ValueError, match="scale 'easy' is incomplete: missing item\\(s\\) easy_neg_2"):
        score(inst, {"easy_pos_1": 7, "easy_pos_2": 6, "easy_neg_1": 1})
    with pytest.raises(ValueError, match="unknown item\\(s\\) zzz"):
        score(inst, {"zzz": 3})
    with pytest.raises(ValueError, match="not an integer 1-7"):
        score(inst, {"easy_pos_1": 0, "easy_pos_2": 6, "easy_neg_1": 1, "easy_neg_2": 2})


def test_placeholders_are_filled_and_malformed_ones_refused(inst, tmp_path) -> None:
    from surveys.instrument import placeholders

    item = inst.items["prefer_pos_2"]
    assert placeholders(item.text) == ("agent",)
    assert item.worded({"agent": "car"}) == "I would recommend this interface to a friend who has a car."
    with pytest.raises(KeyError):
        item.worded({})
    bad = tmp_path / "instrument.yaml"
    bad.write_text(DEFAULT_PATH.read_text().replace("teach the {agent}.", "teach the {Agent Name}."))
    with pytest.raises(InstrumentError, match="prefer_pos_1.*placeholders must look like"):
        load_instrument(bad)
