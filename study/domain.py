"""The study domains as data: tasks (with the names participants read) and style dimensions (with
names, units, ranges, tolerances and display precision).

Read by the protocol loader (which tasks a domain has), the session engine (how many style values a
target has, which tolerances apply), scoring and the app (what a style means and how to print it)
instead of guessing from `len(style)` or hard-coding "km/h", "ft" and "cm".

The ranges are the environments' own (`study.envs.driving_scene`, `study.envs.robot_geometry`).
`study_domain(protocol)` gives the domain of one protocol: its tasks, and its tolerances per style
dimension.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Optional, Sequence

from study.envs.driving_scene import GAP_RANGE_FT, SPEED_RANGE_KMH
from study.envs.driving_scene import TASKS as DRIVING_TASKS
from study.envs.robot_geometry import STYLE_RANGE_CM, TASK_SPECS

ROBOT_TASKS: tuple[str, ...] = tuple(TASK_SPECS)


@dataclass(frozen=True)
class TaskInfo:
    """A task id and the name a participant reads."""

    id: str
    name: str


@dataclass(frozen=True)
class StyleDim:
    """One style dimension: what it is (`name` in a sentence, `short` beside a value), its unit,
    the environment's range, the protocol's tolerance (None outside a protocol) and the decimals
    to print it with."""

    key: str
    name: str
    short: str
    unit: str
    low: float
    high: float
    decimals: int
    tolerance: Optional[float] = None

    @property
    def range(self) -> tuple[float, float]:
        """(low, high) in the dimension's unit."""
        return (self.low, self.high)

    def format(self, value: float) -> str:
        """`value` with its unit, e.g. "70 km/h" or "31.5 cm"."""
        return f"{value:.{self.decimals}f} {self.unit}"


@dataclass(frozen=True)
class StudyDomain:
    """A domain's tasks and style dimensions (`id`: "driving" or "robot"); `task_error_unit`: the
    unit of an attempt's task error (robot: the end position's distance from the goal), None
    where the domain has none; `agent`: what the participant teaches, as the instructions and
    the questionnaire items name it ("robot", "car")."""

    id: str
    tasks: tuple[TaskInfo, ...]
    dims: tuple[StyleDim, ...]
    task_error_unit: Optional[str] = None
    agent: str = "robot"

    @property
    def words(self) -> dict[str, str]:
        """The words that fill the instrument's placeholders (`{agent}`) in this domain."""
        return {"agent": self.agent}

    @property
    def task_ids(self) -> tuple[str, ...]:
        return tuple(t.id for t in self.tasks)

    @property
    def style_dim(self) -> int:
        """Number of style values of a target (driving 2, robot 1)."""
        return len(self.dims)

    @property
    def tolerance(self) -> tuple[float, ...]:
        """Per dimension, the protocol's tolerance (ValueError outside a protocol)."""
        if any(d.tolerance is None for d in self.dims):
            raise ValueError(f"the {self.id} domain has no tolerances outside a protocol")
        return tuple(float(d.tolerance) for d in self.dims)

    def ranges(self) -> list[tuple[float, float]]:
        """Per dimension, (low, high) in its unit."""
        return [d.range for d in self.dims]

    def task_name(self, task: str) -> str:
        """The participant-facing name of `task` (the id itself if unknown)."""
        return next((t.name for t in self.tasks if t.id == task), task)

    def format_style(self, style: Sequence[float], *, with_names: bool = False) -> str:
        """A style tuple as text, e.g. "70 km/h, 20 ft" (ValueError if the length is wrong)."""
        if len(style) != len(self.dims):
            raise ValueError(f"a {self.id} style has {len(self.dims)} value(s), got {tuple(style)!r}")
        return ", ".join((f"{d.name} " if with_names else "") + d.format(v) for d, v in zip(self.dims, style))

    def with_tolerance(self, tolerance: Sequence[float]) -> "StudyDomain":
        """The domain with the protocol's tolerances (one per dimension)."""
        tol = tuple(float(x) for x in tolerance)
        if len(tol) != len(self.dims):
            raise ValueError(f"the {self.id} domain needs {len(self.dims)} tolerance(s), got {list(tol)}")
        return replace(self, dims=tuple(replace(d, tolerance=t) for d, t in zip(self.dims, tol)))

    def restricted_to(self, tasks: Sequence[str]) -> "StudyDomain":
        """The domain with only `tasks` (in that order)."""
        by_id = {t.id: t for t in self.tasks}
        unknown = [t for t in tasks if t not in by_id]
        if unknown:
            raise ValueError(f"tasks {unknown} are not tasks of the {self.id} domain {list(by_id)}")
        return replace(self, tasks=tuple(by_id[t] for t in tasks))


_NAMES = {"highway": "Highway", "intersection": "Intersection", "handover_plate": "Handover plate",
          "place_cup": "Place cup", "pour_coffee": "Pour coffee"}

DOMAINS: dict[str, StudyDomain] = {
    "driving": StudyDomain(
        "driving", tuple(TaskInfo(t, _NAMES[t]) for t in DRIVING_TASKS),
        (StyleDim("speed", "maximum speed", "max speed", "km/h", *SPEED_RANGE_KMH, decimals=0),
         StyleDim("gap", "minimum distance to the other car", "min gap", "ft", *GAP_RANGE_FT, decimals=0)),
        agent="car",
    ),
    "robot": StudyDomain(
        "robot", tuple(TaskInfo(t, _NAMES[t]) for t in ROBOT_TASKS),
        (StyleDim("distance", "closest the robot comes to you", "closest to you", "cm", *STYLE_RANGE_CM,
                  decimals=1),),
        task_error_unit="cm", agent="robot",
    ),
}


def domain(domain_id: str) -> StudyDomain:
    """The domain `domain_id` (ValueError listing the known ones)."""
    try:
        return DOMAINS[domain_id]
    except KeyError:
        raise ValueError(f"unknown domain {domain_id!r}; expected one of {sorted(DOMAINS)}") from None


def study_domain(protocol: Any) -> StudyDomain:
    """The domain of a `study.protocols.Protocol`: its tasks (in protocol order) and tolerances."""
    return domain(protocol.domain).restricted_to(protocol.tasks).with_tolerance(protocol.tolerance)
