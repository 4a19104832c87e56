"""Typed, validated view of a protocol file (`load_protocol`).

Every field is checked when the file is read, so a typo in an experimenter's edit fails at start-up
with a message naming the file and the field, never in the middle of a session.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from study.domain import DOMAINS as _DOMAINS
from study.domain import StudyDomain, study_domain
from study.protocols.consent import Texts, parse_texts

DOMAINS = {d.id: d.task_ids for d in _DOMAINS.values()}  # domain -> its task ids
INTERFACES = ("slider", "square", "queries")
ACQUISITIONS = ("mutual_information", "volume_removal", "random")


@dataclass(frozen=True)
class TargetSpec:
    """`count` targets in `task` (None: every task at once); `preview` enables the sim preview."""

    task: Optional[str]
    count: int
    preview: bool


@dataclass(frozen=True)
class Sampling:
    """Target sampling: uniform in the style range shrunk by `margin` (fraction of the range at each
    end), at least `min_distance_from_demos` from every training demo (robot: cm; driving:
    Euclidean in range units)."""

    margin: float
    min_distance_from_demos: float


@dataclass(frozen=True)
class Practice:
    """Free practice before each method's test block, `minutes` long, with a visible timer."""

    minutes: float
    skippable: bool

    @property
    def seconds(self) -> float:
        return 60.0 * self.minutes


@dataclass(frozen=True)
class AprelSettings:
    """APReL: the task whose trajectories a query shows, the acquisition function and the feature
    map of the reward ("linear" per SPEC §5, or "quadratic": see `study.preference`)."""

    query_task: str
    acquisition: str
    features: str = "linear"


@dataclass(frozen=True)
class FinalQuestions:
    """End of session: ask the preferred method and/or open comments."""

    preferred: bool
    comments: bool


@dataclass(frozen=True)
class Protocol:
    """A study protocol: what a participant does, in which order, and how it is scored."""

    id: str
    title: str
    conditions: tuple[str, ...]
    domain: str
    interfaces: dict[str, str]
    tasks: tuple[str, ...]
    targets: tuple[TargetSpec, ...]
    sampling: Sampling
    tolerance: tuple[float, ...]  # per style dimension, in style units
    attempt_limit: Optional[int]  # real attempts per target; None = no limit
    practice: Optional[Practice]
    aprel: Optional[AprelSettings]
    questionnaire: dict[str, tuple[str, ...]]  # method -> scale ids of the surveys instrument
    comments: bool
    final: FinalQuestions
    path: Path
    texts: Optional[Texts] = None  # consent, contacts, decline, debrief, completion (always set by parse_protocol)

    @property
    def style_dim(self) -> int:
        """1 for the robot (distance, cm), 2 for driving (speed km/h, gap ft)."""
        return len(self.tolerance)

    @property
    def study_domain(self) -> StudyDomain:
        """This protocol's tasks and style dimensions (names, units, ranges, tolerances)."""
        return study_domain(self)

    @property
    def n_targets(self) -> int:
        """Targets per test block."""
        return sum(t.count for t in self.targets)


class _Reader:
    """Field accessors that raise ValueError naming the file and the field."""

    def __init__(self, path: Path, data: dict[str, Any]):
        self.path, self.data = path, data

    def fail(self, field: str, problem: str) -> ValueError:
        return ValueError(f"protocol file {self.path}: field '{field}' {problem}")

    def get(self, field: str, kind: type | tuple[type, ...], source: Any = None, optional: bool = False) -> Any:
        src = self.data if source is None else source
        if field.split(".")[-1] not in src:
            if optional:
                return None
            raise self.fail(field, "is missing")
        value = src[field.split(".")[-1]]
        if value is None and optional:
            return None
        if isinstance(value, bool) and kind in (int, float, (int, float)):
            raise self.fail(field, f"must be a number, got {value!r}")
        if not isinstance(value, kind):
            names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
            raise self.fail(field, f"must be a {names}, got {value!r}")
        return value


def _non_finite(value: Any, field: str) -> Iterator[tuple[str, float]]:
    """(field, value) of every NaN or infinite number anywhere in `value` (YAML `.nan`, `.inf`)."""
    if isinstance(value, float) and not math.isfinite(value):
        yield field, value
    elif isinstance(value, dict):
        for k, x in value.items():
            yield from _non_finite(x, f"{field}.{k}" if field else str(k))
    elif isinstance(value, list):
        for i, x in enumerate(value):
            yield from _non_finite(x, f"{field}[{i}]")


def parse_protocol(path: Path, data: dict[str, Any]) -> Protocol:
    """Validate the raw mapping of `path` into a Protocol (ValueError naming file and field).

    Every number anywhere in the file must be finite (no `.nan`, `.inf`).
    """
    r = _Reader(path, data)
    for field, value in _non_finite(data, ""):
        raise r.fail(field, f"must be a finite number, got {value!r}")
    pid = r.get("id", str)
    if pid != path.stem:
        raise r.fail("id", f"must equal the file name {path.stem!r}, got {pid!r}")
    conditions = tuple(r.get("conditions", list))
    if len(conditions) < 2 or len(set(conditions)) != len(conditions) or not all(isinstance(c, str) for c in conditions):
        raise r.fail("conditions", f"must list at least two distinct method ids, got {list(conditions)}")
    domain = r.get("domain", str)
    if domain not in DOMAINS:
        raise r.fail("domain", f"must be one of {sorted(DOMAINS)}, got {domain!r}")
    interfaces = r.get("interfaces", dict)
    for m in conditions:
        if interfaces.get(m) not in INTERFACES:
            raise r.fail(f"interfaces.{m}", f"must be one of {list(INTERFACES)}, got {interfaces.get(m)!r}")
    tasks = tuple(r.get("tasks", list))
    if not tasks or any(t not in DOMAINS[domain] for t in tasks):
        raise r.fail("tasks", f"must be tasks of the {domain} domain {list(DOMAINS[domain])}, got {list(tasks)}")
    targets = []
    for i, raw in enumerate(r.get("targets", list)):
        f = f"targets[{i}]"
        if not isinstance(raw, dict):
            raise r.fail(f, f"must be a mapping, got {raw!r}")
        task = r.get(f"{f}.task", str, raw, optional=True)
        if task is not None and task not in tasks:
            raise r.fail(f"{f}.task", f"must be one of {list(tasks)} or null, got {task!r}")
        count = r.get(f"{f}.count", int, raw)
        if count < 1:
            raise r.fail(f"{f}.count", f"must be >= 1, got {count}")
        targets.append(TargetSpec(task, count, bool(r.get(f"{f}.preview", bool, raw))))
    if not targets:
        raise r.fail("targets", "must list at least one target")
    s = r.get("sampling", dict)
    margin = float(r.get("sampling.margin", (int, float), s))
    if not 0 <= margin < 0.5:
        raise r.fail("sampling.margin", f"must be in [0, 0.5), got {margin}")
    min_dist = float(r.get("sampling.min_distance_from_demos", (int, float), s))
    if min_dist < 0:
        raise r.fail("sampling.min_distance_from_demos", f"must be >= 0, got {min_dist}")
    raw_tol = r.get("tolerance", list)
    if any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in raw_tol):
        raise r.fail("tolerance", f"must list numbers, got {raw_tol!r}")
    tol = tuple(float(x) for x in raw_tol)
    want = _DOMAINS[domain].style_dim
    if len(tol) != want or any(x <= 0 for x in tol):
        raise r.fail("tolerance", f"must list {want} positive number(s) for the {domain} domain, got {list(tol)}")
    limit = r.get("attempt_limit", int, optional=True)
    if limit is not None and limit < 1:
        raise r.fail("attempt_limit", f"must be >= 1 or null, got {limit}")
    practice = None
    raw_p = r.get("practice", dict, optional=True)
    if raw_p is not None:
        minutes = float(r.get("practice.minutes", (int, float), raw_p))
        if minutes <= 0:
            raise r.fail("practice.minutes", f"must be > 0, got {minutes}")
        practice = Practice(minutes, bool(r.get("practice.skippable", bool, raw_p)))
    aprel = None
    if "queries" in interfaces.values():
        raw_a = r.get("aprel", dict)
        qt = r.get("aprel.query_task", str, raw_a)
        if qt not in tasks:
            raise r.fail("aprel.query_task", f"must be one of {list(tasks)}, got {qt!r}")
        acq = r.get("aprel.acquisition", str, raw_a)
        if acq not in ACQUISITIONS:
            raise r.fail("aprel.acquisition", f"must be one of {list(ACQUISITIONS)}, got {acq!r}")
        from study.preference import FEATURE_MAPS

        feats = r.get("aprel.features", str, raw_a, optional=True) or "linear"
        if feats not in FEATURE_MAPS:
            raise r.fail("aprel.features", f"must be one of {list(FEATURE_MAPS)}, got {feats!r}")
        aprel = AprelSettings(qt, acq, feats)
    raw_q = r.get("questionnaire", dict)
    questionnaire = {}
    for m in conditions:
        scales = raw_q.get(m, [])
        if not isinstance(scales, list) or not all(isinstance(x, str) for x in scales):
            raise r.fail(f"questionnaire.{m}", f"must be a list of scale ids, got {scales!r}")
        questionnaire[m] = tuple(scales)
    raw_f = r.get("final", dict)
    final = FinalQuestions(bool(r.get("final.preferred", bool, raw_f)), bool(r.get("final.comments", bool, raw_f)))
    texts = parse_texts(r.fail, data)
    return Protocol(
        id=pid, title=r.get("title", str), conditions=conditions, domain=domain,
        interfaces={m: interfaces[m] for m in conditions}, tasks=tasks, targets=tuple(targets),
        sampling=Sampling(margin, min_dist), tolerance=tol, attempt_limit=limit, practice=practice,
        aprel=aprel, questionnaire=questionnaire, comments=bool(r.get("comments", bool)), final=final,
        path=path, texts=texts,
    )
