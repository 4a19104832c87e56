"""The driving data set: the 176-style grid x 2 tasks = 352 trajectories, its file, training sets.

Order of the trajectories: task-major (``tasks`` order), then speed (``SPEED_GRID_KMH``), then gap
(``GAP_GRID_FT``): ``index = task_id * 176 + i_speed * 11 + i_gap``.

The file is a ``.npz`` (no pickles) holding ``states`` (N, T, 4) m, ``commanded`` and ``measured``
(N, 2) (km/h, ft), ``task_ids`` (N,), ``tasks``, ``dt`` (s), ``units``, ``format_version``,
``generator_version`` (changes whenever the scripted scenarios change) and ``seed``.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from study.datasets.npzfile import load_or_build, read_npz, write_npz_atomic
from study.envs.driving import TASKS, generate_trajectory, measure_style

log = logging.getLogger(__name__)

FORMAT_VERSION = 1
GENERATOR_VERSION = "2"  # bump when driving_sim/driving_control change trajectories
SPEED_GRID_KMH = np.linspace(40.0, 100.0, 16)
GAP_GRID_FT = np.linspace(10.0, 30.0, 11)
CORNERS: tuple[tuple[float, float], ...] = ((40.0, 10.0), (40.0, 30.0), (100.0, 10.0), (100.0, 30.0))
N_LABEL_CLASSES = len(CORNERS)
# The corner of the canonical square each label class stands for (class c <-> CORNERS[c]):
# -1 = the low end (40 km/h, 10 ft), +1 = the high end, per style dimension.
LABEL_CORNERS = np.array([[-1.0 if v == lo else 1.0 for v, lo in zip(c, (40.0, 10.0))] for c in CORNERS])
LABEL_MODES = ("extremes", "intermediate")
DEFAULT_PATH = Path("data") / "driving_dataset.npz"
UNITS = np.array(["states=m", "commanded=km/h,ft", "measured=km/h,ft", "dt=s"])
_KEYS = ("states", "commanded", "measured", "task_ids", "tasks", "dt", "units", "format_version",
         "generator_version", "seed")


@dataclass(frozen=True)
class DrivingDataset:
    """Trajectories ``states`` (N, T, 4) m every ``dt`` s; styles (km/h, ft) ``commanded`` and
    ``measured`` (N, 2); ``task_ids`` (N,) index ``tasks``; ``seed`` the build seed;
    ``generator_version`` the scenario version that produced it."""

    states: np.ndarray
    commanded: np.ndarray
    measured: np.ndarray
    task_ids: np.ndarray
    tasks: tuple[str, ...]
    dt: float
    seed: int = 0
    generator_version: str = GENERATOR_VERSION

    def __len__(self) -> int:
        return int(self.states.shape[0])

    def task_indices(self, task: str) -> np.ndarray:
        """Indices (into the data set) of the trajectories of ``task``."""
        if task not in self.tasks:
            raise ValueError(f"unknown task {task!r}; the data set has {list(self.tasks)}")
        return np.flatnonzero(self.task_ids == self.tasks.index(task))

    def index_of(self, task: str, speed_kmh: float, gap_ft: float) -> int:
        """Index of the trajectory of ``task`` commanded with exactly this style (km/h, ft)."""
        idx = self.task_indices(task)
        hit = idx[np.all(np.isclose(self.commanded[idx], [speed_kmh, gap_ft], atol=1e-6), axis=1)]
        if hit.size == 0:
            raise ValueError(f"no {task} trajectory with style ({speed_kmh:g} km/h, {gap_ft:g} ft)")
        return int(hit[0])


def grid_styles() -> np.ndarray:
    """The 176 styles (km/h, ft), speed-major: (16 * 11, 2)."""
    s, g = np.meshgrid(SPEED_GRID_KMH, GAP_GRID_FT, indexing="ij")
    return np.stack([s.ravel(), g.ravel()], axis=1)


def build_driving_dataset(
    seed: int = 0, progress: Callable[[int, int], None] | None = None
) -> DrivingDataset:
    """Generate and measure all 352 trajectories; ``progress(done, total)`` after each one.

    The scenarios are scripted, so the seed changes nothing in the trajectories (it is recorded).
    """
    styles = grid_styles()
    total = len(TASKS) * len(styles)
    states, commanded, measured, task_ids = [], [], [], []
    for t, task in enumerate(TASKS):
        for speed, gap in styles:
            traj = generate_trajectory(task, float(speed), float(gap), seed=seed)
            states.append(traj.states)
            commanded.append((speed, gap))
            measured.append(measure_style(traj.states, task, traj.dt))
            task_ids.append(t)
            if progress is not None:
                progress(len(states), total)
    return DrivingDataset(
        states=np.stack(states),
        commanded=np.asarray(commanded, dtype=np.float64),
        measured=np.asarray(measured, dtype=np.float64),
        task_ids=np.asarray(task_ids, dtype=np.int64),
        tasks=tuple(TASKS),
        dt=float(traj.dt),
        seed=int(seed),
    )


def save_driving_dataset(ds: DrivingDataset, path: str | os.PathLike) -> Path:
    """Write ``ds`` to ``path`` (.npz) atomically (a temporary file renamed into place)."""
    return write_npz_atomic(path, dict(
        states=ds.states, commanded=ds.commanded, measured=ds.measured,
        task_ids=ds.task_ids, tasks=np.array(ds.tasks), dt=np.float64(ds.dt), units=UNITS,
        format_version=np.int64(FORMAT_VERSION), generator_version=np.str_(ds.generator_version),
        seed=np.int64(ds.seed),
    ))


def _check_arrays(a: dict[str, np.ndarray]) -> str | None:
    """The first problem with the loaded arrays, or None."""
    states = a["states"]
    if states.ndim != 3 or states.shape[2] != 4 or states.shape[1] < 2 or states.shape[0] < 1:
        return f"states must have shape (N, T, 4), got {states.shape}"
    n = states.shape[0]
    for key in ("commanded", "measured"):
        if a[key].shape != (n, 2):
            return f"{key} must have shape ({n}, 2), got {a[key].shape}"
    for key in ("states", "commanded", "measured"):
        if a[key].dtype.kind != "f" or not np.all(np.isfinite(a[key])):
            return f"{key} must hold finite floats"
    if a["tasks"].ndim != 1 or a["tasks"].dtype.kind != "U" or a["tasks"].size < 1:
        return "tasks must be a 1-D array of task names"
    ids = a["task_ids"]
    if ids.shape != (n,) or ids.dtype.kind not in "iu" or ids.min() < 0 or ids.max() >= a["tasks"].size:
        return f"task_ids must be ({n},) integers indexing {a['tasks'].size} tasks"
    if a["dt"].shape != () or not (np.isfinite(a["dt"]) and a["dt"] > 0):
        return f"dt must be a positive number of seconds, got {a['dt']!r}"
    if a["seed"].shape != () or a["seed"].dtype.kind not in "iu":
        return f"seed must be an integer, got {a['seed']!r}"
    if a["generator_version"].shape != () or a["generator_version"].dtype.kind != "U":
        return f"generator_version must be a string, got {a['generator_version']!r}"
    if a["units"].tolist() != UNITS.tolist():
        return f"units must be {UNITS.tolist()}, got {a['units'].tolist()}"
    return None


def load_driving_dataset(path: str | os.PathLike) -> DrivingDataset:
    """Read and validate a data-set file; ``ValueError`` names the file and the problem."""
    path = Path(path)
    a = read_npz(path, _KEYS, "driving")
    version = a["format_version"]
    if version.shape != () or version.dtype.kind not in "iu" or int(version) != FORMAT_VERSION:
        raise ValueError(
            f"{path}: format_version {version.tolist()!r} is not supported (expected {FORMAT_VERSION})"
        )
    problem = _check_arrays(a)
    if problem:
        raise ValueError(f"{path}: {problem}")
    return DrivingDataset(
        states=a["states"], commanded=a["commanded"], measured=a["measured"],
        task_ids=a["task_ids"].astype(np.int64), tasks=tuple(str(t) for t in a["tasks"]),
        dt=float(a["dt"]), seed=int(a["seed"]), generator_version=str(a["generator_version"]),
    )


def load_or_build_driving_dataset(path: str | os.PathLike | None = None, seed: int = 0) -> DrivingDataset:
    """The cached data set at ``path`` (default ``data/driving_dataset.npz`` under the working
    directory); built and written there when missing, unreadable, stale (other generator version)
    or built with another seed."""
    return load_or_build(Path(path) if path is not None else DEFAULT_PATH, load_driving_dataset,
                         lambda: build_driving_dataset(seed=seed), save_driving_dataset, seed,
                         GENERATOR_VERSION, log)


@dataclass(frozen=True)
class TrainingSelection:
    """A training set: ``indices`` (n,) into the data set, ``labels`` (n,) (-1 unlabeled, else the
    label class), ``label_styles`` (classes, 2) the style (km/h, ft) of each class."""

    indices: np.ndarray
    labels: np.ndarray
    label_styles: np.ndarray
    label_mode: str
    seed: int


def _intermediate_styles(ds: DrivingDataset, rng: np.random.Generator) -> np.ndarray:
    """``N_LABEL_CLASSES`` distinct styles strictly inside the style range present in every task."""
    common = None
    for t in range(len(ds.tasks)):
        here = {tuple(s) for s in np.round(ds.commanded[ds.task_ids == t], 9)}
        common = here if common is None else common & here
    lo, hi = ds.commanded.min(axis=0), ds.commanded.max(axis=0)
    inner = sorted(s for s in common or () if np.all((np.array(s) > lo) & (np.array(s) < hi)))
    if len(inner) < N_LABEL_CLASSES:
        raise ValueError(f"the data set has only {len(inner)} intermediate styles shared by all tasks")
    pick = rng.choice(len(inner), size=N_LABEL_CLASSES, replace=False)
    return np.array([inner[i] for i in pick])


def select_training_set(
    ds: DrivingDataset, seed: int, n_random_per_task: int = 4, label_mode: str = "extremes"
) -> TrainingSelection:
    """Pick a training set, deterministic in ``seed`` (a ``numpy.random.Generator``).

    Per task (in ``ds.tasks`` order): the trajectories of the 4 label styles, labelled 0..3, then
    ``n_random_per_task`` others drawn without replacement, unlabeled (-1), sorted by index.

    * ``"extremes"`` (PECAN, Ours-L ignores the labels): label styles are the corners
      (40,10), (40,30), (100,10), (100,30) -> labels 0, 1, 2, 3; unlabeled ones are non-corner styles.
    * ``"intermediate"`` (Ours-X): 4 distinct random styles strictly inside the grid (neither speed
      nor gap at a range end), the same 4 in every task, labelled 0..3 in the order drawn; unlabeled
      ones are drawn from every other style of the task (corners included).
    """
    if label_mode not in LABEL_MODES:
        raise ValueError(f"unknown label_mode {label_mode!r}; expected one of {list(LABEL_MODES)}")
    if isinstance(n_random_per_task, bool) or not isinstance(n_random_per_task, (int, np.integer)) \
            or n_random_per_task < 0:
        raise ValueError(f"n_random_per_task must be a non-negative integer, got {n_random_per_task!r}")
    rng = np.random.default_rng(seed)
    label_styles = np.array(CORNERS) if label_mode == "extremes" else _intermediate_styles(ds, rng)
    indices, labels = [], []
    for task in ds.tasks:
        labelled = [ds.index_of(task, s, g) for s, g in label_styles]
        rest = np.setdiff1d(ds.task_indices(task), labelled)
        if n_random_per_task > rest.size:
            raise ValueError(
                f"n_random_per_task={n_random_per_task} exceeds the {rest.size} unlabeled {task} trajectories"
            )
        extra = np.sort(rng.choice(rest, size=int(n_random_per_task), replace=False))
        indices += labelled + extra.tolist()
        labels += list(range(len(labelled))) + [-1] * extra.size
    return TrainingSelection(
        indices=np.asarray(indices, dtype=np.int64), labels=np.asarray(labels, dtype=np.int64),
        label_styles=label_styles.astype(np.float64), label_mode=label_mode, seed=int(seed),
    )
