"""Study 1 demonstration data set: 6 shared demos + a participant's 2 Pour Coffee extremes.

Order (N = 8): handover_plate at the closest, intermediate, farthest style; place_cup likewise;
pour_coffee closest, farthest. Shared demos are the canonical demonstrator paths (seed 0) at the
range ends and its middle. The participant's Pour Coffee extremes are imported recordings or
demonstrator paths whose variation comes from the participant seed: the shape seed, and how far
inside the range ends (0–1.5 cm) the commanded extremes lie. The participant seed is a SHA-256
hash of the code (stable across processes and machines) unless given.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from study.envs import robot

FORMAT_VERSION = 1
SHARED_TASKS = ("handover_plate", "place_cup")
PARTICIPANT_TASK = "pour_coffee"
CLOSEST, FARTHEST, UNLABELED = 0, 1, -1
LABEL_CORNERS = np.array([[-1.0], [1.0]])  # class CLOSEST at the slider's low end, FARTHEST at the high end
EXTREME_JITTER_CM = 1.5  # participant extremes are commanded up to this far inside the range
MIN_EXTREME_GAP_CM = 5.0  # imported extremes closer than this cannot be told apart
MAX_IMPORT_TASK_ERROR_CM = 5.0  # an imported Pour Coffee demo must end this close to the goal
_ARRAYS = ("trajectories", "labels", "task_ids", "styles_cm", "commanded_cm", "task_errors_cm")


@dataclass(frozen=True)
class RobotDataset:
    """Demos of one participant. `trajectories` (N, T, 6) rad; `labels` (N,) 0 = closest extreme,
    1 = farthest, -1 unlabeled; `task_ids` (N,) index `tasks`; `styles_cm` (N,) measured by FK;
    `commanded_cm` (N,) the demonstrator's command (NaN for imports); `task_errors_cm` (N,);
    `sources` (N,) "demonstrator seed=S" or the imported file; `seed` the participant seed."""

    trajectories: np.ndarray
    labels: np.ndarray
    task_ids: np.ndarray
    tasks: tuple[str, ...]
    styles_cm: np.ndarray
    commanded_cm: np.ndarray
    task_errors_cm: np.ndarray
    sources: tuple[str, ...]
    participant_code: str
    seed: int


def participant_seed(code: str) -> int:
    """A 32-bit seed from the participant code (SHA-256; the same in every process)."""
    digest = hashlib.sha256(f"pecan-robot-pour/{code}".encode()).digest()
    return int.from_bytes(digest[:4], "big")


def _pour_from_demonstrator(seed: int) -> list[tuple[np.ndarray, int, float, str]]:
    rng = np.random.default_rng(seed)
    lo, hi = robot.style_range(PARTICIPANT_TASK)
    jitter = rng.uniform(0.0, EXTREME_JITTER_CM, size=2)
    shape_seeds = rng.integers(1, 2**31 - 1, size=2)
    out = []
    for label, style, shape_seed in ((CLOSEST, lo + jitter[0], shape_seeds[0]),
                                     (FARTHEST, hi - jitter[1], shape_seeds[1])):
        q = robot.generate_demo(PARTICIPANT_TASK, float(style), seed=int(shape_seed))
        out.append((q, label, float(style), f"demonstrator seed={int(shape_seed)}"))
    return out


def _pour_from_files(files: Sequence[str | Path]) -> list[tuple[np.ndarray, int, float, str]]:
    from study.envs.robot_import import load_recorded_demo

    if len(files) != 2:
        raise ValueError(f"give exactly 2 Pour Coffee recordings (the two extremes), got {len(files)}")
    demos = [load_recorded_demo(f) for f in files]
    styles = [robot.measure_style(d.joints, PARTICIPANT_TASK) for d in demos]
    for d in demos:
        err = robot.task_error(d.joints, PARTICIPANT_TASK)
        if err > MAX_IMPORT_TASK_ERROR_CM:
            raise ValueError(
                f"{d.source}: ends {err:.1f} cm from the pour_coffee goal "
                f"(at most {MAX_IMPORT_TASK_ERROR_CM:g} cm)"
            )
    if abs(styles[0] - styles[1]) < MIN_EXTREME_GAP_CM:
        raise ValueError(
            f"the Pour Coffee recordings keep {styles[0]:.1f} and {styles[1]:.1f} cm from the user; "
            f"the two extremes must differ by at least {MIN_EXTREME_GAP_CM:g} cm"
        )
    order = np.argsort(styles)
    return [(demos[k].joints, label, float("nan"), demos[k].source)
            for label, k in zip((CLOSEST, FARTHEST), order)]


def build_robot_dataset(participant_code: str, seed: int | None = None,
                        pour_files: Sequence[str | Path] | None = None) -> RobotDataset:
    """The 8-demo training set of one participant (see the module docstring).

    `seed` overrides the code-derived participant seed; `pour_files` (2 CSV/NPZ recordings)
    replaces the demonstrator's Pour Coffee extremes (labelled by their measured styles).
    """
    code = str(participant_code).strip()
    if not code:
        raise ValueError("participant code must not be empty")
    seed = participant_seed(code) if seed is None else int(seed)
    lo, hi = robot.style_range(SHARED_TASKS[0])
    rows: list[tuple[str, np.ndarray, int, float, str]] = []
    for task in SHARED_TASKS:
        for label, style in ((CLOSEST, lo), (UNLABELED, (lo + hi) / 2), (FARTHEST, hi)):
            rows.append((task, robot.generate_demo(task, style), label, style, "demonstrator seed=0"))
    pour = _pour_from_files(pour_files) if pour_files else _pour_from_demonstrator(seed)
    rows += [(PARTICIPANT_TASK, q, label, style, src) for q, label, style, src in pour]
    tasks = tuple(robot.TASKS)
    return RobotDataset(
        trajectories=np.stack([r[1] for r in rows]),
        labels=np.array([r[2] for r in rows], dtype=int),
        task_ids=np.array([tasks.index(r[0]) for r in rows], dtype=int),
        tasks=tasks,
        styles_cm=np.array([robot.measure_style(r[1], r[0]) for r in rows]),
        commanded_cm=np.array([r[3] for r in rows], dtype=float),
        task_errors_cm=np.array([robot.task_error(r[1], r[0]) for r in rows]),
        sources=tuple(r[4] for r in rows),
        participant_code=code,
        seed=seed,
    )


def save_robot_dataset(ds: RobotDataset, path: str | Path) -> Path:
    """Write the data set as a .npz (with `format_version`); creates parent directories."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as fh:
        np.savez(
            fh,
            format_version=np.array(FORMAT_VERSION),
            tasks=np.array(ds.tasks),
            sources=np.array(ds.sources),
            participant_code=np.array(ds.participant_code),
            seed=np.array(ds.seed, dtype=np.int64),
            **{name: getattr(ds, name) for name in _ARRAYS},
        )
    return path


def load_robot_dataset(path: str | Path) -> RobotDataset:
    """Read a data set written by `save_robot_dataset`; ValueError on another format version."""
    path = Path(path)
    with np.load(path, allow_pickle=False) as z:
        version = int(z["format_version"]) if "format_version" in z.files else None
        if version != FORMAT_VERSION:
            raise ValueError(f"{path}: robot data set format {version}, expected {FORMAT_VERSION}")
        missing = [k for k in (*_ARRAYS, "tasks", "sources", "participant_code", "seed")
                   if k not in z.files]
        if missing:
            raise ValueError(f"{path}: missing {', '.join(missing)}")
        arrays = {name: np.array(z[name]) for name in _ARRAYS}
        ds = RobotDataset(
            tasks=tuple(str(t) for t in z["tasks"]),
            sources=tuple(str(s) for s in z["sources"]),
            participant_code=str(z["participant_code"]),
            seed=int(z["seed"]),
            **arrays,
        )
    n = len(ds.trajectories)
    if ds.trajectories.ndim != 3 or any(len(arrays[k]) != n for k in _ARRAYS) or len(ds.sources) != n:
        raise ValueError(f"{path}: arrays disagree on the number of demos")
    return ds
