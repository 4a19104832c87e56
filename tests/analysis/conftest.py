"""Fixtures: a small study database with known values, built from db.models."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pytest
from sqlalchemy import create_engine
from sqlalchemy.orm import Session as OrmSession

from db import models
from db.session import init_db
from surveys import load_instrument


@dataclass
class Att:
    """One attempt: real or preview, with its errors."""

    real: bool = True
    style_error: float | None = None
    task_error: float | None = None
    success: bool = False
    outcomes: tuple[tuple[str, float, float], ...] = ()  # (task, achieved_style_1, achieved_style_2)


@dataclass
class Tgt:
    """One target and its attempts in order."""

    attempts: list[Att]
    status: str = "succeeded"


@dataclass
class Person:
    """One participant's session in one study."""

    code: str
    targets: dict[str, list[Tgt]]
    answers: dict[str, dict[str, int]] = field(default_factory=dict)
    preferred: str | None = None
    status: str = "completed"
    withdrawn: bool = False
    simulated: bool = False
    practice: bool = True
    order: list[str] | None = None  # the participant's condition order (default: the study's)


def build_db(path: Path, study_id: str, conditions: list[str], people: list[Person]) -> str:
    """Create a SQLite database at `path` holding `people` in `study_id`; returns the URL."""
    url = f"sqlite:///{path}"
    init_db(url).dispose()  # the Alembic schema: db.export reads only migrated databases
    engine = create_engine(url)
    with OrmSession(engine) as s:
        if s.get(models.Study, study_id) is None:
            s.add(models.Study(id=study_id, title=f"Test {study_id}", conditions=conditions))
        for k, person in enumerate(people):
            p = models.Participant(code=person.code, withdrawn=person.withdrawn)
            order = person.order or conditions
            sess = models.Session(
                participant=p, study_id=study_id, enrollment_index=k, order_index=k % 2,
                condition_order=order, status=person.status, simulated=person.simulated,
            )
            s.add_all([p, sess])
            for pos, method in enumerate(order):
                blocks = [("test", person.targets.get(method, []))]
                if person.practice:  # practice attempts must never count
                    blocks.append(("practice", [Tgt([Att(style_error=99.0)] * 9)]))
                for kind, targets in blocks:
                    block = models.Block(session=sess, method=method, position=pos, kind=kind)
                    s.add(block)
                    for i, tgt in enumerate(targets):
                        target = models.Target(
                            block=block, index=i, target_style_1=50.0, target_style_2=20.0,
                            tolerance_1=15.0, tolerance_2=5.0, status=tgt.status,
                        )
                        s.add(target)
                        for n, a in enumerate(tgt.attempts, start=1):
                            attempt = models.Attempt(
                                target=target, number=n, kind="click" if a.real else "preview",
                                is_real=a.real, style_error=a.style_error,
                                task_error=a.task_error, success=a.success,
                            )
                            s.add(attempt)
                            for task, s1, s2 in a.outcomes:
                                d1, d2 = s1 - target.target_style_1, s2 - target.target_style_2
                                s.add(models.AttemptOutcome(
                                    attempt=attempt, task=task, achieved_style_1=s1,
                                    achieved_style_2=s2, style_error=(d1**2 + d2**2) ** 0.5,
                                    within_tolerance=abs(d1) <= 15.0 and abs(d2) <= 5.0,
                                ))
            s.flush()
            for method, items in person.answers.items():
                for item_id, value in items.items():
                    s.add(models.QuestionnaireAnswer(
                        session_id=sess.id, method=method, item_id=item_id, value=value
                    ))
                s.add(models.OpenAnswer(session_id=sess.id, method=method, question_id="liked",
                                        text=f"comment {person.code}"))
            if person.preferred:
                s.add(models.OpenAnswer(session_id=sess.id, method="final",
                                        question_id="preferred_method", text=person.preferred))
        s.commit()
    engine.dispose()
    return url


def answers_for(study_id: str, base: int) -> dict[str, int]:
    """Every item of the study's scales answered `base` (positive) / 8 - base (negative)."""
    inst = load_instrument()
    out = {}
    for item in inst.items_for(study_id, "any"):
        value = min(7, max(1, base))
        out[item.id] = 8 - value if item.reverse else value
    return out


@pytest.fixture
def make_db(tmp_path):
    """Factory: make_db(study_id, conditions, people) -> URL of a fresh SQLite file."""
    counter = iter(range(1000))

    def _make(study_id: str, conditions: list[str], people: list[Person]) -> str:
        return build_db(tmp_path / f"study{next(counter)}.sqlite", study_id, conditions, people)

    return _make


@pytest.fixture
def kit():
    """The fixture-building helpers (test files cannot import conftest under importlib mode)."""
    from types import SimpleNamespace

    return SimpleNamespace(Att=Att, Tgt=Tgt, Person=Person, answers_for=answers_for)
