"""Train, cache and load the models a study needs, and assemble the engine's resources.

- Driving (studies `driving` and `followup`): one PECAN model, trained once on the user-study
  training set (24 demos: `select_training_set(ds, seed=0, n_random_per_task=8)`) and cached in
  `<models dir>/driving_pecan.pt` with a JSON sidecar (training indices, latent-task map).
- Robot (study `robot`): per participant, PECAN and SeGMA trained on
  `build_robot_dataset(code)` (3 tasks, style_dim 1), cached in `<models dir>/robot/<code>/`.

The models directory is `$PECAN_STUDY_MODELS_DIR`, else `data/models` under the project root.
`PECAN_STUDY_FAKE_MODELS=1` swaps in the tiny fakes of `study.engine.fakes` (dry runs, tests).
Progress callbacks get `(fraction in [0, 1], message)`.
"""

from __future__ import annotations

import itertools
import json
import os
import threading
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from study.engine.resources import DrivingResources, LoadedModel, RobotResources

ROOT = Path(__file__).resolve().parents[1]
DRIVING_SEED = 0  # seed of the driving training-set selection and of the PECAN training
N_RANDOM_PER_TASK = 8  # user study: 8 extremes + 16 random demos (SPEC §4)
# PecanConfig overrides of the driving study model. The library defaults are tuned for the
# simulation benchmark's metrics on 16 demos; for the participants' square, tanh, 3000 steps and
# the pooled style input give a space simulated users navigate far better. Follow-up pilot, 20
# simulated participants, seed 0, attempts per target and success rate: library defaults
# (ReLU, 1500 steps, cluster-standardised style input) 4.90 and 64 %; + 3000 steps 4.96 and 68 %;
# + tanh 4.33 and 75 %; + tanh, 3000 steps 3.99 and 70 %; + tanh, 3000 steps, pooled style
# input 3.09 and 93 % (paper: 2.1). Same method, losses and labels; training takes ~6 s, once
# (the model is cached and retrained whenever this full config changes).
DRIVING_STUDY_CONFIG: dict[str, Any] = {"activation": "tanh", "max_steps": 3000, "style_normalization": "pooled"}
# PecanConfig overrides of the participants' robot PECAN models (1-D style, 3 tasks). Robot pilot,
# 3 simulated participants, seed 0, real attempts per target and success rate: library defaults
# (1500 steps) 1.33 and 83 %; 400 steps 1.08 and 100 % (the same as the earlier defaults, pooled
# style input and 400 steps). The longer schedule helps the driving benchmark, not these users.
ROBOT_STUDY_CONFIG: dict[str, Any] = {"max_steps": 400}
ROBOT_METHODS = ("pecan", "segma")
Progress = Callable[[float, str], None]

_CACHE: dict[tuple[str, str], Any] = {}
_LOCK = threading.Lock()


def models_dir() -> Path:
    """Where trained models are cached."""
    return Path(os.environ.get("PECAN_STUDY_MODELS_DIR", ROOT / "data" / "models"))


def driving_model_path() -> Path:
    return models_dir() / "driving_pecan.pt"


def robot_model_dir(code: str) -> Path:
    return models_dir() / "robot" / code


def _sidecar(path: Path) -> Path:
    return path.with_suffix(".json")


def task_index_from(model: Any, trajectories: np.ndarray, task_ids: np.ndarray, tasks: tuple[str, ...]) -> dict[str, int]:
    """Map each environment task to the latent task most of its demos encode to (majority vote).

    ValueError when two tasks share a latent task (the task encoder did not separate the tasks).
    """
    latent = np.asarray(model.encode_tasks(trajectories))
    out = {}
    for k, task in enumerate(tasks):
        mine = latent[np.asarray(task_ids) == k]
        out[task] = int(np.bincount(mine, minlength=model.n_tasks).argmax())
    if len(set(out.values())) != len(tasks):
        raise ValueError(f"the model maps several tasks to one latent task: {out}")
    return out


def decoder_task_index(model: Any, trajectories: np.ndarray, task_ids: np.ndarray, tasks: tuple[str, ...]) -> tuple[dict[str, int], float]:
    """The one-to-one map task -> latent task whose decoder best reconstructs that task's demos
    from their own style codes, and its mean squared error (what a participant would see)."""
    z = np.asarray(model.encode_styles(trajectories))
    n = len(tasks)
    cost = np.zeros((n, model.n_tasks))
    for t in range(n):
        idx = np.flatnonzero(np.asarray(task_ids) == t)
        for k in range(model.n_tasks):
            cost[t, k] = np.mean([np.mean((np.asarray(model.decode(z[i], task=k)) - trajectories[i]) ** 2) for i in idx])
    best = min(itertools.permutations(range(model.n_tasks), n), key=lambda p: sum(cost[t, p[t]] for t in range(n)))
    return {task: int(best[t]) for t, task in enumerate(tasks)}, float(np.mean([cost[t, best[t]] for t in range(n)]))


def _report(progress: Optional[Progress], lo: float, hi: float, message: str) -> Callable[[int, int, float], None]:
    """Adapt a trainer's progress(step, total, loss) to progress(fraction, message) in [lo, hi]."""

    def cb(step: int, total: int, loss: float) -> None:
        if progress is not None:
            progress(lo + (hi - lo) * min(1.0, step / max(total, 1)), f"{message} (loss {loss:.4f})")

    return cb


# ---------------------------------------------------------------------------- driving
def latent_box(model: Any, trajectories: np.ndarray, labels: np.ndarray) -> tuple[list[float], list[float]]:
    """Per latent dimension, (min, max) of the style codes of the labelled demos (labels >= 0):
    the box the interface's [-1, 1]^d is mapped onto (see `LoadedModel`)."""
    labelled = np.asarray(labels) >= 0
    if not labelled.any():
        raise ValueError("no labelled demos to span the canonical space")
    codes = np.asarray(model.encode_styles(np.asarray(trajectories)[labelled]), dtype=np.float64)
    low, high = codes.min(axis=0), codes.max(axis=0)
    flat = high - low < 1e-6  # a degenerate dimension: keep a small box around it
    low, high = np.where(flat, low - 0.5, low), np.where(flat, high + 0.5, high)
    return [float(x) for x in low], [float(x) for x in high]


def driving_study_config(n_tasks: int) -> Any:
    """The full PecanConfig of the driving study model: the library defaults + DRIVING_STUDY_CONFIG."""
    from pecan import PecanConfig

    return PecanConfig(n_tasks=n_tasks, style_dim=2, **DRIVING_STUDY_CONFIG)


def cached_driving_model_is_current(path: Path) -> bool:
    """Whether `path` and its sidecar exist and were trained with today's full driving study config
    (DRIVING_STUDY_CONFIG over today's library defaults): a model cached under other settings, or
    before a library default changed, is retrained rather than silently reused."""
    if not (path.is_file() and _sidecar(path).is_file()):
        return False
    try:
        meta = json.loads(_sidecar(path).read_text())
        stored = meta["config"]
        return stored == driving_study_config(int(stored["n_tasks"])).to_dict()
    except (OSError, ValueError, KeyError, TypeError):
        return False


def ensure_driving_model(progress: Optional[Progress] = None, force: bool = False) -> Path:
    """Train and cache the driving PECAN model unless a valid cached one exists; returns its path."""
    from pecan import train_pecan
    from study.datasets.driving import LABEL_CORNERS, load_or_build_driving_dataset, select_training_set

    path = driving_model_path()
    if not force and cached_driving_model_is_current(path):
        return path
    if progress:
        progress(0.0, "loading the driving data set")
    ds = load_or_build_driving_dataset()
    sel = select_training_set(ds, DRIVING_SEED, n_random_per_task=N_RANDOM_PER_TASK)
    trajs = np.asarray(ds.states)[sel.indices]
    cfg = driving_study_config(len(ds.tasks))
    model = train_pecan(trajs, sel.labels, cfg, seed=DRIVING_SEED, label_corners=LABEL_CORNERS,
                        progress=_report(progress, 0.05, 0.95, "training PECAN on 24 driving demos"))
    task_index = task_index_from(model, trajs, np.asarray(ds.task_ids)[sel.indices], tuple(ds.tasks))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.pt")
    model.save(tmp)
    os.replace(tmp, path)
    _sidecar(path).write_text(json.dumps({
        "training_indices": [int(i) for i in sel.indices], "labels": [int(x) for x in sel.labels],
        "task_index": task_index, "seed": DRIVING_SEED, "config_overrides": DRIVING_STUDY_CONFIG,
        "config": cfg.to_dict(),
    }, indent=1))
    if progress:
        progress(1.0, "driving model ready")
    return path


def load_driving_resources(features: str = "linear") -> DrivingResources:
    """The cached driving model (trained on first use), the measure and the APReL pools built with
    the feature map `features` (see `study.preference`)."""
    from pecan.methods import load_model
    from study.datasets.driving import load_or_build_driving_dataset
    from study.envs.driving import measure_style
    from study.preference import driving_pool, learned_behaviour

    path = ensure_driving_model()
    try:
        meta = json.loads(_sidecar(path).read_text())
        model = load_model(path)
    except (ValueError, OSError, KeyError) as exc:  # a stale or damaged cache: train it again, once
        print(f"retraining the cached driving model ({exc})")
        path = ensure_driving_model(force=True)
        meta = json.loads(_sidecar(path).read_text())
        model = load_model(path)
    ds = load_or_build_driving_dataset()
    tasks = tuple(ds.tasks)
    low, high = latent_box(model, np.asarray(ds.states)[meta["training_indices"]], np.asarray(meta["labels"]))
    return DrivingResources(
        models={"pecan": LoadedModel(model, {t: int(i) for t, i in meta["task_index"].items()},
                                     np.asarray(low), np.asarray(high))},
        measure=measure_style, dt=float(ds.dt),
        demo_styles=np.asarray(ds.commanded, dtype=np.float64)[meta["training_indices"]],
        pools={t: driving_pool(ds, t, features=features) for t in tasks},
        dataset_states=np.asarray(ds.states), dataset_styles=np.asarray(ds.measured, dtype=np.float64),
        learned_behaviour=learned_behaviour,
    )


# ---------------------------------------------------------------------------- robot
def robot_models_ready(code: str) -> bool:
    """Whether both robot models of participant `code` are trained and cached."""
    d = robot_model_dir(code)
    return all((d / f"{m}.pt").is_file() for m in ROBOT_METHODS) and (d / "meta.json").is_file()


def _train_separating(train: Callable[[int], Any], trajs: np.ndarray, task_ids: np.ndarray, tasks: tuple[str, ...],
                      seed: int, tries: int) -> tuple[Any, dict[str, int], int, float]:
    """Train with seeds seed, seed+1, … until the task encoder separates the tasks; if none does in
    `tries` seeds, keep the model whose decoder-based task map reconstructs the demos best.

    Returns (model, task map, seed used, reconstruction MSE of the map).
    """
    best = None
    for s in range(seed, seed + tries):
        model = train(s)
        index, err = decoder_task_index(model, trajs, task_ids, tasks)
        try:
            task_index_from(model, trajs, task_ids, tasks)
            return model, index, s, err
        except ValueError:
            if best is None or err < best[3]:
                best = (model, index, s, err)
    return best


def prepare_robot_models(code: str, progress: Optional[Progress] = None, seed: int = 0, tries: int = 4) -> dict[str, Path]:
    """Train participant `code`'s PECAN and SeGMA on the shared demos + their Pour Coffee extremes.

    A model whose task encoder merges two tasks is retrained with the next seed (up to `tries`);
    the latent task behind each environment task is the decoder-based one-to-one map.
    """
    from pecan import PecanConfig, train_pecan
    from pecan.baselines.segma import SegmaConfig, train_segma
    from study.datasets.robot import LABEL_CORNERS, build_robot_dataset

    if progress:
        progress(0.0, "building the demonstrations")
    ds = build_robot_dataset(code)
    trajs = np.asarray(ds.trajectories)
    ids = np.asarray(ds.task_ids)
    tasks = tuple(ds.tasks)
    n = len(tasks)
    trainers = {
        "pecan": (lambda s: train_pecan(trajs, np.asarray(ds.labels),
                                        PecanConfig(n_tasks=n, style_dim=1, **ROBOT_STUDY_CONFIG), seed=s,
                                        label_corners=LABEL_CORNERS,
                                        progress=_report(progress, 0.05, 0.5, f"training PECAN (seed {s})"))),
        "segma": (lambda s: train_segma(trajs, ids, SegmaConfig(n_tasks=n, style_dim=1), seed=s,
                                        progress=_report(progress, 0.5, 0.95, f"training SeGMA (seed {s})"))),
    }
    d = robot_model_dir(code)
    d.mkdir(parents=True, exist_ok=True)
    meta: dict[str, Any] = {"tasks": list(tasks), "styles_cm": [float(x) for x in ds.styles_cm],
                            "task_ids": [int(x) for x in ids], "task_index": {}, "seeds": {}}
    paths = {}
    for name, train in trainers.items():
        model, index, used, err = _train_separating(train, trajs, ids, tasks, seed, tries)
        meta["task_index"][name], meta["seeds"][name] = index, used
        meta.setdefault("reconstruction_mse", {})[name] = err
        meta.setdefault("latent_box", {})[name] = latent_box(model, trajs, np.asarray(ds.labels))
        paths[name] = d / f"{name}.pt"
        model.save(paths[name])
    (d / "meta.json").write_text(json.dumps(meta, indent=1))
    with _LOCK:
        _CACHE.pop(("robot", code), None)
    if progress:
        progress(1.0, "models ready")
    return paths


def _robot_model(d: Path, meta: dict[str, Any], method: str) -> LoadedModel:
    """One cached robot model with its task map and latent box (models cached before the box was
    recorded in meta.json decode the slider value as it is)."""
    from pecan.methods import load_model

    box = meta.get("latent_box", {}).get(method)
    low, high = (np.asarray(box[0]), np.asarray(box[1])) if box else (None, None)
    return LoadedModel(load_model(d / f"{method}.pt"), meta["task_index"][method], low, high)


def load_robot_resources(code: str) -> RobotResources:
    """Participant `code`'s robot models (ValueError if not prepared), measure and backend."""
    from study.envs.robot import measure_style, style_range
    from study.envs.robot_backend import SimulatedRobotBackend

    if not robot_models_ready(code):
        raise ValueError(f"the robot models of participant {code!r} are not prepared yet (experimenter console: Prepare models)")
    d = robot_model_dir(code)
    meta = json.loads((d / "meta.json").read_text())
    styles = np.asarray(meta["styles_cm"], dtype=np.float64)
    ids = np.asarray(meta["task_ids"])
    return RobotResources(
        models={m: _robot_model(d, meta, m) for m in ROBOT_METHODS},
        measure=measure_style, backend=SimulatedRobotBackend(), style_range=style_range,
        demo_styles={t: styles[ids == k] for k, t in enumerate(meta["tasks"])},
    )


# ---------------------------------------------------------------------------- both
def load_resources(protocol: Any, code: str) -> DrivingResources | RobotResources:
    """The engine's resources for `protocol` (a study.protocols.Protocol) and participant `code`,
    cached per process (driving: shared by every participant)."""
    features = protocol.aprel.features if getattr(protocol, "aprel", None) else "linear"
    key = ("robot", code) if protocol.domain == "robot" else ("driving", features)
    with _LOCK:
        if key not in _CACHE:
            if os.environ.get("PECAN_STUDY_FAKE_MODELS") == "1":
                _CACHE[key] = _fake_resources(protocol.domain)
            elif protocol.domain == "robot":
                _CACHE[key] = load_robot_resources(code)
            else:
                _CACHE[key] = load_driving_resources(features)
        return _CACHE[key]


def _fake_resources(domain: str) -> DrivingResources | RobotResources:
    """PECAN_STUDY_FAKE_MODELS=1: tiny stand-in models (study.engine.fakes) for dry runs and the
    browser tests; never for a real session."""
    from study.engine import fakes

    return fakes.fake_robot_resources() if domain == "robot" else fakes.fake_driving_resources(grid=(8, 6))


def clear_cache() -> None:
    """Forget loaded resources (after retraining, or in tests)."""
    with _LOCK:
        _CACHE.clear()
