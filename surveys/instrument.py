"""The questionnaire instrument: a YAML file read into typed, validated objects.

`load_instrument()` rejects a malformed file with an `InstrumentError` (a `ValueError`) whose
message starts with the file path and names the offending key, scale or item.

An item text may hold placeholders such as `{agent}` (what the participant teaches: a robot, a
car): `Item.worded(words)` fills them; which words exist is the caller's (the study's) business,
`placeholders(text)` lists the ones a text uses.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import yaml

DEFAULT_PATH = Path(__file__).resolve().parent / "instrument.yaml"
LIKERT_POINTS = tuple(range(1, 8))

_TOP_KEYS = {"version", "anchors", "scales", "studies", "open_questions", "final_question",
             "final_open_questions"}
_REQUIRED_TOP = {"anchors", "scales", "studies", "final_question"}
_SCALE_KEYS = {"label", "items"}
_ITEM_KEYS = {"id", "text", "reverse"}
_STUDY_KEYS = {"scales"}
_QUESTION_KEYS = {"id", "text"}


_PLACEHOLDER = re.compile(r"\{([^{}]*)\}")
_WORD = re.compile(r"^[a-z][a-z0-9_]*$")


def placeholders(text: str) -> tuple[str, ...]:
    """The `{name}` placeholders of an item text, in order of first use."""
    return tuple(dict.fromkeys(_PLACEHOLDER.findall(text)))


def fill(text: str, words: dict[str, str]) -> str:
    """`text` with each `{name}` replaced by `words[name]` (KeyError naming a missing word)."""
    return _PLACEHOLDER.sub(lambda m: words[m.group(1)], text)


class InstrumentError(ValueError):
    """The instrument file is malformed; the message names the file and the problem."""


@dataclass(frozen=True)
class Item:
    """One 7-point Likert item; `reverse` items are negatively worded and scored as 8 - x."""

    id: str
    text: str
    scale: str
    reverse: bool = False

    def worded(self, words: dict[str, str]) -> str:
        """The text as a participant reads it, its placeholders filled from `words`."""
        return fill(self.text, words)


@dataclass(frozen=True)
class Scale:
    """A scale: the mean of its (reverse-scored where flagged) items."""

    id: str
    label: str
    items: tuple[Item, ...]


@dataclass(frozen=True)
class Question:
    """A question without a Likert answer: free text, or a choice when `choices` is set."""

    id: str
    text: str
    choices: tuple[str, ...] = ()


@dataclass(frozen=True)
class Instrument:
    """The whole questionnaire: anchors, scales, which study asks which scales, open questions."""

    path: Path
    version: int
    anchors: dict[int, str]
    scales: dict[str, Scale]
    studies: dict[str, tuple[str, ...]]
    open_questions: tuple[Question, ...]
    final_question: Question
    final_open_questions: tuple[Question, ...] = ()  # free text asked once at the end

    def rows(self) -> list[dict[str, object]]:
        """The whole instrument as flat rows for export: every Likert item (with its scale,
        reverse flag and 1-7 range), every open question, the final preference question."""
        studies_of = {
            scale: " ".join(s for s, listed in self.studies.items() if scale in listed)
            for scale in self.scales
        }
        out: list[dict[str, object]] = []
        for scale in self.scales.values():
            for item in scale.items:
                out.append({
                    "kind": "likert", "id": item.id, "asked": "after each method",
                    "scale": scale.id, "scale_label": scale.label, "text": item.text,
                    "reverse": item.reverse, "min": LIKERT_POINTS[0], "max": LIKERT_POINTS[-1],
                    "scoring": "8 - value" if item.reverse else "value",
                    "studies": studies_of[scale.id], "preference": False,
                })
        for q in self.open_questions:
            out.append({"kind": "open", "id": q.id, "asked": "after each method", "text": q.text,
                        "studies": " ".join(self.studies), "preference": False})
        out.append({"kind": "choice", "id": self.final_question.id, "asked": "once, at the end",
                    "text": self.final_question.text, "studies": " ".join(self.studies),
                    "scoring": "the chosen method id (the study's conditions)",
                    "preference": True})
        for q in self.final_open_questions:
            out.append({"kind": "open", "id": q.id, "asked": "once, at the end", "text": q.text,
                        "studies": " ".join(self.studies), "preference": False})
        return out

    @property
    def items(self) -> dict[str, Item]:
        """Every item of every scale, by id."""
        return {item.id: item for scale in self.scales.values() for item in scale.items}

    def _study_scales(self, study_id: str) -> tuple[str, ...]:
        if study_id not in self.studies:
            raise ValueError(
                f"unknown study {study_id!r} in {self.path}; "
                f"studies with a questionnaire: {', '.join(sorted(self.studies))}"
            )
        return self.studies[study_id]

    def scales_for(self, study_id: str) -> list[Scale]:
        """The scales `study_id` asks, in file order of the study's list."""
        return [self.scales[s] for s in self._study_scales(study_id)]

    def items_for(self, study_id: str, method: str) -> list[Item]:
        """The Likert items asked after `method` in `study_id` (the same for every method)."""
        if not isinstance(method, str) or not method.strip():
            raise ValueError(f"method must be a non-empty string, got {method!r}")
        return [item for scale in self.scales_for(study_id) for item in scale.items]

    def open_questions_for(self, study_id: str, method: str) -> list[Question]:
        """The free-text questions asked after `method` in `study_id`."""
        self.items_for(study_id, method)  # validates both arguments
        return list(self.open_questions)

    def final_question_for(self, study_id: str, methods: Sequence[str]) -> Question:
        """The end-of-session preference question; its choices are the study's `methods`."""
        self._study_scales(study_id)
        choices = tuple(methods)
        if len(choices) < 2 or len(set(choices)) != len(choices):
            raise ValueError(f"the preference question needs 2+ distinct methods, got {choices!r}")
        q = self.final_question
        return Question(id=q.id, text=q.text, choices=choices)


def load_instrument(path: str | Path | None = None) -> Instrument:
    """Read and validate the instrument at `path` (default: `surveys/instrument.yaml`)."""
    file = Path(path) if path is not None else DEFAULT_PATH
    if not file.is_file():
        raise InstrumentError(f"{file}: instrument file not found")
    raw = file.read_bytes()
    key = (file, hashlib.sha256(raw).digest())
    if key in _PARSED:
        return _PARSED[key]
    try:
        data = yaml.safe_load(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise InstrumentError(f"{file}: not UTF-8 text (byte {exc.start})") from None
    except yaml.YAMLError as exc:
        raise InstrumentError(f"{file}: not valid YAML ({exc})") from exc
    instrument = _PARSED[key] = _parse(file, data)
    return instrument


# parsed instruments by (file, content digest): every session engine asks for the instrument; an
# edited file has another digest and is parsed again
_PARSED: dict[tuple[Path, bytes], Instrument] = {}


def _fail(file: Path, message: str) -> InstrumentError:
    return InstrumentError(f"{file}: {message}")


def _check_keys(file: Path, where: str, obj: Any, allowed: set[str], required: set[str]) -> None:
    if not isinstance(obj, dict):
        raise _fail(file, f"{where} must be a mapping, got {type(obj).__name__}")
    unknown = sorted(set(map(str, obj)) - allowed)
    if unknown:
        raise _fail(file, f"unknown key(s) {unknown} in {where}; allowed: {sorted(allowed)}")
    missing = sorted(required - set(obj))
    if missing:
        raise _fail(file, f"missing key(s) {missing} in {where}")


def _text(file: Path, where: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _fail(file, f"{where} must be a non-empty string, got {value!r}")
    return value.strip()


def _parse(file: Path, data: Any) -> Instrument:
    _check_keys(file, "the top level", data, _TOP_KEYS, _REQUIRED_TOP)
    version = data.get("version", 1)
    if not isinstance(version, int) or isinstance(version, bool):
        raise _fail(file, f"version must be an integer, got {version!r}")
    anchors = _parse_anchors(file, data["anchors"])
    scales = _parse_scales(file, data["scales"])
    studies = _parse_studies(file, data["studies"], scales)
    questions = _parse_questions(file, "open_questions", data.get("open_questions") or [])
    final = _parse_questions(file, "final_question", [data["final_question"]])[0]
    closing = _parse_questions(file, "final_open_questions", data.get("final_open_questions") or [])
    taken = set()
    for q in (*questions, final, *closing):
        if q.id in taken:
            raise _fail(file, f"duplicate question id {q.id!r}")
        taken.add(q.id)
    return Instrument(file, version, anchors, scales, studies, questions, final, closing)


def _parse_anchors(file: Path, raw: Any) -> dict[int, str]:
    if not isinstance(raw, dict) or sorted(raw) != list(LIKERT_POINTS):
        keys = sorted(raw) if isinstance(raw, dict) else raw
        raise _fail(file, f"anchors must label exactly the points 1..7, got {keys!r}")
    return {int(k): _text(file, f"anchor {k}", v) for k, v in sorted(raw.items())}


def _parse_scales(file: Path, raw: Any) -> dict[str, Scale]:
    if not isinstance(raw, dict) or not raw:
        raise _fail(file, "scales must be a non-empty mapping of scale id -> scale")
    seen: dict[str, str] = {}
    scales: dict[str, Scale] = {}
    for scale_id, body in raw.items():
        where = f"scale {scale_id!r}"
        _check_keys(file, where, body, _SCALE_KEYS, _SCALE_KEYS)
        if not isinstance(body["items"], list) or not body["items"]:
            raise _fail(file, f"{where}: items must be a non-empty list")
        items = []
        for n, item in enumerate(body["items"], start=1):
            _check_keys(file, f"{where} item {n}", item, _ITEM_KEYS, {"id", "text"})
            item_id = _text(file, f"{where} item {n} id", item["id"])
            if item_id in seen:
                raise _fail(
                    file, f"duplicate item id {item_id!r} (scales {seen[item_id]!r} and {scale_id!r})"
                )
            seen[item_id] = str(scale_id)
            reverse = item.get("reverse", False)
            if not isinstance(reverse, bool):
                raise _fail(file, f"item {item_id!r}: reverse must be true or false, got {reverse!r}")
            text = _text(file, f"item {item_id!r} text", item["text"])
            bad = [p for p in placeholders(text) if not _WORD.match(p)]
            if bad or text.count("{") != text.count("}"):
                raise _fail(file, f"item {item_id!r}: placeholders must look like {{agent}}, got {text!r}")
            items.append(Item(item_id, text, str(scale_id), reverse))
        if not any(i.reverse for i in items) or all(i.reverse for i in items):
            raise _fail(
                file,
                f"{where} needs both a positively worded item and a negatively worded "
                "(reverse: true) item",
            )
        label = _text(file, f"{where} label", body["label"])
        scales[str(scale_id)] = Scale(str(scale_id), label, tuple(items))
    return scales


def _parse_studies(file: Path, raw: Any, scales: dict[str, Scale]) -> dict[str, tuple[str, ...]]:
    if not isinstance(raw, dict) or not raw:
        raise _fail(file, "studies must be a non-empty mapping of study id -> {scales: [...]}")
    studies = {}
    for study_id, body in raw.items():
        where = f"study {study_id!r}"
        _check_keys(file, where, body, _STUDY_KEYS, _STUDY_KEYS)
        listed = body["scales"]
        if not isinstance(listed, list) or not listed:
            raise _fail(file, f"{where}: scales must be a non-empty list")
        unknown = [s for s in listed if s not in scales]
        if unknown:
            raise _fail(file, f"{where} lists unknown scale(s) {unknown}; defined: {sorted(scales)}")
        if len(set(listed)) != len(listed):
            raise _fail(file, f"{where} lists a scale twice: {listed}")
        studies[str(study_id)] = tuple(listed)
    return studies


def _parse_questions(file: Path, where: str, raw: Any) -> tuple[Question, ...]:
    if not isinstance(raw, list):
        raise _fail(file, f"{where} must be a list of {{id, text}} questions")
    out = []
    for n, q in enumerate(raw, start=1):
        _check_keys(file, f"{where} entry {n}", q, _QUESTION_KEYS, _QUESTION_KEYS)
        qid = _text(file, f"{where} entry {n} id", q["id"])
        out.append(Question(qid, _text(file, f"{where} entry {n} text", q["text"])))
    return tuple(out)
