"""Typed, validated view of a protocol file (`load_protocol`).

Every field is checked when the file is read, so a typo in an experimenter's edit fails at start-up
with a message naming the file and the field, never in the middle of a session. A key the schema
does not know, at any level, is an error with the closest known key suggested (`attempt_limt`:
"did you mean 'attempt_limit'?"): the known keys are the fields of the dataclasses below
(`Protocol` and the sections it holds), so a section added to them is accepted without a list to
keep in step.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import typing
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


PLAN_TESTS = ("t", "wilcoxon")  # as analysis/primary_tests.toml: paired t, Wilcoxon signed-rank
PLAN_CORRECTIONS = ("holm", "bonferroni", "none")
PLAN_BASES = ("estimate", "ci_bound")


@dataclass(frozen=True)
class Hypothesis:
    """A confirmatory hypothesis: `dv` (a DV column of `analysis.dvs.DVS`, or `scale:<id>`) is
    lower (or higher) under one method: `direction` "pecan < aprel"; tested two-tailed by `test`
    and supported when the corrected p < alpha and the difference has the predicted sign."""

    id: str
    statement: str
    dv: str
    direction: str
    test: str

    @property
    def lower(self) -> str:
        """The method predicted lower (`direction` is normalised to "lower < higher")."""
        return self.direction.split("<")[0].strip()

    @property
    def higher(self) -> str:
        """The method predicted higher."""
        return self.direction.split("<")[1].strip()


@dataclass(frozen=True)
class PilotEffect:
    """The pilot estimate the power analysis uses: d_z of `hypothesis` with its 95 % CI."""

    source: str
    hypothesis: str
    dz: float
    ci: tuple[float, float]


@dataclass(frozen=True)
class SampleSize:
    """Planned participants (completing both methods) and the power analysis that gives them:
    `power` at the pilot's d_z (`basis: estimate`) or at its CI bound nearer 0 (`ci_bound`)."""

    planned: int
    power: float
    basis: str
    pilot: PilotEffect


@dataclass(frozen=True)
class AnalysisPlan:
    """The registered analysis plan of a study (`pecan-study plan`), frozen at first enrollment."""

    hypotheses: tuple[Hypothesis, ...]
    alpha: float
    correction: str  # over the hypotheses (the confirmatory family)
    sample_size: SampleSize
    stopping_rule: str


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
    plan: Optional[AnalysisPlan] = None  # the registered analysis plan (`study.plan`)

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


# top-level keys that are not fields of Protocol: the participant texts (study.protocols.consent)
TEXT_KEYS = ("consent", "debrief", "completion")
_NOT_IN_FILE = ("path", "texts")  # Protocol fields the loader fills, never written in a file


def did_you_mean(name: object, known: typing.Sequence[str]) -> str:
    """"; did you mean 'x'?" for the known key closest to `name` (empty if none is close)."""
    close = difflib.get_close_matches(str(name), list(known), n=1, cutoff=0.6)
    return f"; did you mean '{close[0]}'?" if close else ""


def _section_class(hint: Any) -> Optional[type]:
    """The dataclass a field's type holds (`Optional[Practice]`, `tuple[TargetSpec, ...]`), or None."""
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        return hint
    for arg in typing.get_args(hint):
        found = _section_class(arg)
        if found is not None:
            return found
    return None


def known_keys(cls: type) -> tuple[str, ...]:
    """The keys a file may give for dataclass `cls` (for `Protocol`: its fields and TEXT_KEYS)."""
    names = tuple(f.name for f in dataclasses.fields(cls) if f.name not in _NOT_IN_FILE)
    return names + TEXT_KEYS if cls is Protocol else names


def unknown_keys(data: Any, cls: type = Protocol, where: str = "") -> Iterator[tuple[str, str]]:
    """(field, problem) for every key of `data` that the schema of `cls` does not know, at every
    level of the sections that are dataclasses (mappings, and lists of mappings such as targets)."""
    if not isinstance(data, dict):
        return
    known = known_keys(cls)
    hints = typing.get_type_hints(cls)
    for key, value in data.items():
        field = f"{where}.{key}" if where else str(key)
        if key not in known:
            section = f"the '{where}' section" if where else "a protocol"
            yield field, f"is not a known field of {section}{did_you_mean(key, known)} (known: {', '.join(known)})"
            continue
        sub = _section_class(hints.get(key))
        if sub is None:
            continue
        if isinstance(value, dict):
            yield from unknown_keys(value, sub, field)
        elif isinstance(value, list):
            for i, item in enumerate(value):
                yield from unknown_keys(item, sub, f"{field}[{i}]")


def _method_keys(r: "_Reader", field: str, raw: dict[str, Any], conditions: tuple[str, ...]) -> None:
    """A per-method mapping (interfaces, questionnaire) may only name the protocol's conditions."""
    for key in raw:
        if key not in conditions:
            raise r.fail(f"{field}.{key}", f"is not one of the conditions {list(conditions)}"
                         f"{did_you_mean(key, conditions)}")


def parse_protocol(path: Path, data: dict[str, Any]) -> Protocol:
    """Validate the raw mapping of `path` into a Protocol (ValueError naming file and field).

    Every number anywhere in the file must be finite (no `.nan`, `.inf`); every key must be one the
    schema knows (`unknown_keys`).
    """
    r = _Reader(path, data)
    for field, value in _non_finite(data, ""):
        raise r.fail(field, f"must be a finite number, got {value!r}")
    for field, problem in unknown_keys(data):
        raise r.fail(field, problem)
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
    _method_keys(r, "interfaces", interfaces, conditions)
    for m in conditions:
        if interfaces.get(m) not in INTERFACES:
            raise r.fail(f"interfaces.{m}", f"must be one of {list(INTERFACES)}, got {interfaces.get(m)!r}")
    tasks = tuple(r.get("tasks", list))
    if not tasks or any(t not in DOMAINS[domain] for t in tasks):
        bad = next((t for t in tasks if t not in DOMAINS[domain]), None)
        hint = did_you_mean(bad, DOMAINS[domain]) if isinstance(bad, str) else ""
        raise r.fail("tasks", f"must be tasks of the {domain} domain {list(DOMAINS[domain])}, got {list(tasks)}{hint}")
    if len(set(tasks)) != len(tasks):
        raise r.fail("tasks", f"lists a task twice: {list(tasks)}")
    targets = []
    for i, raw in enumerate(r.get("targets", list)):
        f = f"targets[{i}]"
        if not isinstance(raw, dict):
            raise r.fail(f, f"must be a mapping, got {raw!r}")
        task = r.get(f"{f}.task", str, raw, optional=True)
        if task is not None and task not in tasks:
            raise r.fail(f"{f}.task", f"must be one of {list(tasks)} or null, got {task!r}{did_you_mean(task, tasks)}")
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
            raise r.fail("aprel.query_task", f"must be one of {list(tasks)}, got {qt!r}{did_you_mean(qt, tasks)}")
        acq = r.get("aprel.acquisition", str, raw_a)
        if acq not in ACQUISITIONS:
            raise r.fail("aprel.acquisition", f"must be one of {list(ACQUISITIONS)}, got {acq!r}")
        from study.preference import FEATURE_MAPS

        feats = r.get("aprel.features", str, raw_a, optional=True) or "linear"
        if feats not in FEATURE_MAPS:
            raise r.fail("aprel.features", f"must be one of {list(FEATURE_MAPS)}, got {feats!r}")
        aprel = AprelSettings(qt, acq, feats)
    raw_q = r.get("questionnaire", dict)
    _method_keys(r, "questionnaire", raw_q, conditions)
    questionnaire = {}
    for m in conditions:
        scales = raw_q.get(m, [])
        if not isinstance(scales, list) or not all(isinstance(x, str) for x in scales):
            raise r.fail(f"questionnaire.{m}", f"must be a list of scale ids, got {scales!r}")
        questionnaire[m] = tuple(scales)
    raw_f = r.get("final", dict)
    final = FinalQuestions(bool(r.get("final.preferred", bool, raw_f)), bool(r.get("final.comments", bool, raw_f)))
    texts = parse_texts(r.fail, data)
    raw_plan = r.get("plan", dict, optional=True)
    plan = None if raw_plan is None else _parse_plan(r, raw_plan, conditions, questionnaire)
    return Protocol(
        id=pid, title=r.get("title", str), conditions=conditions, domain=domain,
        interfaces={m: interfaces[m] for m in conditions}, tasks=tasks, targets=tuple(targets),
        sampling=Sampling(margin, min_dist), tolerance=tol, attempt_limit=limit, practice=practice,
        aprel=aprel, questionnaire=questionnaire, comments=bool(r.get("comments", bool)), final=final,
        path=path, texts=texts, plan=plan,
    )


def _dv_names(questionnaire: dict[str, tuple[str, ...]]) -> tuple[str, ...]:
    from analysis.dvs import DVS

    scales = sorted({x for scales in questionnaire.values() for x in scales})
    return tuple(c for c, _ in DVS) + tuple(f"scale:{x}" for x in scales)


def _text(r: "_Reader", field: str, raw: dict[str, Any]) -> str:
    value = r.get(field, str, raw)
    if not value.strip():
        raise r.fail(field, "must not be empty")
    return value.strip()


def _parse_plan(r: "_Reader", raw: dict[str, Any], conditions: tuple[str, ...],
                questionnaire: dict[str, tuple[str, ...]]) -> AnalysisPlan:
    """The `plan` section: hypotheses, alpha, correction, sample size, stopping rule."""
    dvs = _dv_names(questionnaire)
    hypotheses = []
    raw_h = r.get("plan.hypotheses", list, raw)
    if not raw_h:
        raise r.fail("plan.hypotheses", "must list at least one hypothesis")
    for i, h in enumerate(raw_h):
        f = f"plan.hypotheses[{i}]"
        if not isinstance(h, dict):
            raise r.fail(f, f"must be a mapping, got {h!r}")
        hid = _text(r, f"{f}.id", h)
        if hid in {x.id for x in hypotheses}:
            raise r.fail(f"{f}.id", f"repeats the hypothesis id {hid!r}")
        dv = r.get(f"{f}.dv", str, h)
        if dv not in dvs:
            raise r.fail(f"{f}.dv", f"must be one of {list(dvs)}, got {dv!r}{did_you_mean(dv, dvs)}")
        if dv in {x.dv for x in hypotheses}:
            raise r.fail(f"{f}.dv", f"{dv!r} is already the DV of another hypothesis")
        direction = r.get(f"{f}.direction", str, h)
        sides = [x.strip() for x in direction.replace(">", "<").split("<")]
        if len(sides) != 2 or set(sides) - set(conditions) or sides[0] == sides[1] or (
                len(conditions) != 2):
            raise r.fail(f"{f}.direction", "must compare the two conditions, e.g. "
                         f"'{conditions[0]} < {conditions[-1]}', got {direction!r}")
        lower, higher = sides if "<" in direction else sides[::-1]
        test = r.get(f"{f}.test", str, h)
        if test not in PLAN_TESTS:
            raise r.fail(f"{f}.test", f"must be one of {list(PLAN_TESTS)}, got {test!r}")
        hypotheses.append(Hypothesis(hid, _text(r, f"{f}.statement", h), dv,
                                     f"{lower} < {higher}", test))
    alpha = float(r.get("plan.alpha", (int, float), raw))
    if not 0 < alpha < 0.5:
        raise r.fail("plan.alpha", f"must be in (0, 0.5), got {alpha}")
    correction = r.get("plan.correction", str, raw)
    if correction not in PLAN_CORRECTIONS:
        raise r.fail("plan.correction", f"must be one of {list(PLAN_CORRECTIONS)}, got {correction!r}")
    ss = r.get("plan.sample_size", dict, raw)
    planned = r.get("plan.sample_size.planned", int, ss)
    if planned < 2:
        raise r.fail("plan.sample_size.planned", f"must be >= 2, got {planned}")
    power = float(r.get("plan.sample_size.power", (int, float), ss))
    if not 0.5 <= power < 1:
        raise r.fail("plan.sample_size.power", f"must be in [0.5, 1), got {power}")
    basis = r.get("plan.sample_size.basis", str, ss)
    if basis not in PLAN_BASES:
        raise r.fail("plan.sample_size.basis", f"must be one of {list(PLAN_BASES)}, got {basis!r}")
    rp = r.get("plan.sample_size.pilot", dict, ss)
    f = "plan.sample_size.pilot"
    on = r.get(f"{f}.hypothesis", str, rp)
    if on not in {x.id for x in hypotheses}:
        raise r.fail(f"{f}.hypothesis", f"must be one of the hypothesis ids "
                     f"{[x.id for x in hypotheses]}, got {on!r}")
    dz = r.get(f"{f}.dz", (int, float), rp)
    ci = r.get(f"{f}.ci", list, rp)
    if (len(ci) != 2 or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in ci)
            or not ci[0] <= dz <= ci[1]):
        raise r.fail(f"{f}.ci", f"must be [low, high] around dz = {dz}, got {ci!r}")
    if dz == 0:
        raise r.fail(f"{f}.dz", "must not be 0 (no sample size powers a zero effect)")
    if basis == "ci_bound" and ci[0] <= 0 <= ci[1]:
        raise r.fail("plan.sample_size.basis", f"is ci_bound but the pilot's CI {ci} includes 0: "
                     "no bound gives a sample size")
    pilot = PilotEffect(_text(r, f"{f}.source", rp), on, float(dz), (float(ci[0]), float(ci[1])))
    return AnalysisPlan(tuple(hypotheses), alpha, correction,
                        SampleSize(planned, power, basis, pilot),
                        _text(r, "plan.stopping_rule", raw))
