"""Validating a participant's Likert answers and scoring them into scale means."""

from __future__ import annotations

from numbers import Integral
from statistics import fmean
from typing import Mapping

from surveys.instrument import LIKERT_POINTS, Instrument


def _is_likert(value: object) -> bool:
    return isinstance(value, Integral) and not isinstance(value, bool) and int(value) in LIKERT_POINTS


def validate_answers(instrument: Instrument, study_id: str, answers: Mapping[str, object]) -> None:
    """Raise ValueError naming missing, unknown or invalid items unless `answers` is complete.

    `answers` maps item id -> the value as given (an integer 1-7, before reverse scoring).
    """
    expected = [item.id for scale in instrument.scales_for(study_id) for item in scale.items]
    problems = []
    missing = [i for i in expected if i not in answers]
    if missing:
        problems.append(f"missing item(s): {', '.join(missing)}")
    unknown = sorted(str(k) for k in answers if k not in expected)
    if unknown:
        problems.append(f"item(s) not asked in study {study_id!r}: {', '.join(unknown)}")
    invalid = [f"{i}={answers[i]!r}" for i in expected if i in answers and not _is_likert(answers[i])]
    if invalid:
        problems.append(f"value(s) not an integer 1-7: {', '.join(invalid)}")
    if problems:
        raise ValueError("; ".join(problems))


def scored_value(reverse: bool, value: object) -> int:
    """One item's score: `value` itself, or 8 - value for a reverse-scored item."""
    if not _is_likert(value):
        raise ValueError(f"answer {value!r} is not an integer 1-7")
    return 8 - int(value) if reverse else int(value)


def score(instrument: Instrument, answers: Mapping[str, object]) -> dict[str, float]:
    """Scale means of `answers` (reverse items as 8 - x), for every scale with answered items.

    A scale with only some of its items answered raises ValueError naming the missing ones;
    scales with no answered item are left out; an unknown item id raises ValueError.
    """
    items = instrument.items
    unknown = sorted(str(k) for k in answers if k not in items)
    if unknown:
        raise ValueError(f"unknown item(s) {', '.join(unknown)} (not in {instrument.path})")
    scores: dict[str, float] = {}
    for scale in instrument.scales.values():
        answered = [i for i in scale.items if i.id in answers]
        if not answered:
            continue
        if len(answered) < len(scale.items):
            missing = [i.id for i in scale.items if i.id not in answers]
            raise ValueError(f"scale {scale.id!r} is incomplete: missing item(s) {', '.join(missing)}")
        scores[scale.id] = fmean(scored_value(i.reverse, answers[i.id]) for i in answered)
    return scores
