"""Train and cache the study's models.

- Driving (studies `driving` and `followup`): one PECAN model, trained once on the user-study
  training set (24 demos: `select_training_set(ds, seed=0, n_random_per_task=8)`) and cached in
  `<models dir>/driving_pecan.pt` with a JSON sidecar (training indices, labels, latent-task map,
  full config, and the decoded quality a participant will meet: `study.models.quality`).
- Robot (study `robot`): per participant, PECAN and SeGMA trained on `build_robot_dataset(code)`
  (3 tasks, style_dim 1; PECAN with the measured-style term and the demos' recorded tasks as its
  task groups, `robot_trainers`), cached in `<models dir>/robot/<code>/` with `meta.json`.

Every sidecar binds its checkpoints to their condition (`study.models.loading` checks it): study
domain, participant (robot) or data-set hash (driving), and per checkpoint its method, full config
and file SHA-256 (`model_binding`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from pecan import PecanConfig, train_pecan
from pecan.config import canonical_dict
from pecan.baselines.segma import SegmaConfig, train_segma
from study.datasets.driving import LABEL_CORNERS as DRIVING_LABEL_CORNERS
from study.datasets.driving import load_or_build_driving_dataset, select_training_set
from study.datasets.robot import LABEL_CORNERS as ROBOT_LABEL_CORNERS
from study.datasets.robot import build_robot_dataset
from study.models.config import (
    DRIVING_SEED,
    DRIVING_STUDY_CONFIG,
    N_RANDOM_PER_TASK,
    ROBOT_METHODS,
    driving_study_config,
    robot_study_config,
)
from study.engine.resources import LoadedModel
from study.envs.driving import measure_style as measure_driving_style
from study.envs.driving_style import driving_style_measure
from study.envs.robot import measure_style as measure_robot_style
from study.envs.robot import style_range as robot_style_range
from study.envs.robot_style_torch import robot_style_measure
from study.models.latent_box import latent_box
from study.models.paths import driving_model_path, robot_model_dir, sidecar
from study.models import store
from study.models.quality import QUALITY_TOLERANCE, decoded_quality, quality_summary
from study.models.task_map import decoder_task_index, misplaced_demos, task_index_from

Progress = Callable[[float, str], None]


# ------------------------------------------------------------------ binding a checkpoint to its condition
def model_method(model: Any) -> str:
    """The method a loaded model was trained as: a baseline's stored model type ("segma"), else
    the PECAN model's stored `method` ("pecan")."""
    kind = getattr(model, "model_type", None)
    return str(kind) if kind else str(getattr(model, "method", "unknown"))


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes (binds a sidecar to exactly one checkpoint file)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def dataset_hash(*arrays: Any) -> str:
    """Hex SHA-256 of the training data (shapes + values rounded to 1e-6, so a rebuilt data set
    with the same content hashes the same)."""
    h = hashlib.sha256()
    for a in arrays:
        arr = np.round(np.asarray(a, dtype=np.float64), 6) + 0.0  # + 0.0: -0.0 hashes as 0.0
        h.update(repr(arr.shape).encode())
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


def model_binding(model: Any, path: Path) -> dict[str, Any]:
    """What ties one saved checkpoint to its condition: method, the model's full config as stored in
    the checkpoint (`model_config`; a sidecar's `config` is the study config asked for), file hash."""
    return {"method": model_method(model), "model_config": model.config.to_dict(), "sha256": file_sha256(path)}


def _report(progress: Optional[Progress], lo: float, hi: float, message: str) -> Callable[[int, int, float], None]:
    """Adapt a trainer's progress(step, total, loss) to progress(fraction, message) in [lo, hi]."""

    def cb(step: int, total: int, loss: float) -> None:
        if progress is not None:
            progress(lo + (hi - lo) * min(1.0, step / max(total, 1)), f"{message} (loss {loss:.4f})")

    return cb


def cached_driving_model_is_current(path: Path) -> bool:
    """Whether `path` and its sidecar exist and were trained with today's full driving study config
    (DRIVING_STUDY_CONFIG over today's library defaults): a model cached under other settings, or
    before a library default changed, is retrained rather than silently reused."""
    if not (path.is_file() and sidecar(path).is_file()):
        return False
    try:
        meta = json.loads(sidecar(path).read_text())
        stored = meta["config"]
        # flat (before the config's groups) or grouped, the removed options at their old value dropped
        return canonical_dict(stored) == driving_study_config(int(stored["n_tasks"])).flat_dict()
    except (OSError, ValueError, KeyError, TypeError):
        return False


DRIVING_LOCK = "driving_pecan"


def robot_lock(code: str) -> str:
    """The store lock name of participant `code`'s robot models."""
    return f"robot-{code}"


def _prepared_since(meta_path: Path, requested_at: Optional[float]) -> bool:
    """Whether the sidecar at `meta_path` records a preparation that finished at or after
    `requested_at` (epoch s): then a concurrent request already did the work asked for."""
    if requested_at is None:
        return False
    try:
        return float(json.loads(meta_path.read_text())["prepared_at"]) >= requested_at
    except (OSError, ValueError, KeyError, TypeError):
        return False


def ensure_driving_model(progress: Optional[Progress] = None, force: bool = False,
                         requested_at: Optional[float] = None) -> Path:
    """Train and cache the driving PECAN model unless a valid cached one exists; returns its path.

    Runs under the store's exclusive lock (`study.models.store`): processes asking at the same
    moment train it once; the others wait and reuse it. `force` retrains a current model too,
    unless it was prepared at or after `requested_at` (epoch s; e.g. when Retrain was clicked on
    two servers at once, the second finds the first's fresh model)."""
    path = driving_model_path()

    def current() -> bool:
        if force:
            return _prepared_since(sidecar(path), requested_at)
        return cached_driving_model_is_current(path)

    store.ensure(DRIVING_LOCK, current, lambda: _train_driving(path, progress))
    return path


def driving_training_set(cfg: Optional[PecanConfig] = None) -> tuple[Any, Any, np.ndarray, PecanConfig, Any]:
    """What every try of the driving study model trains on: (data set, selection, the 24 demos'
    states, config, the driving measured-style term). `cfg`: None = `driving_study_config`."""
    ds = load_or_build_driving_dataset()
    sel = select_training_set(ds, DRIVING_SEED, n_random_per_task=N_RANDOM_PER_TASK)
    trajs = np.asarray(ds.states)[sel.indices]
    cfg = driving_study_config(len(ds.tasks)) if cfg is None else cfg
    demo_tasks = [ds.tasks[t] for t in np.asarray(ds.task_ids)[sel.indices]]
    measure = driving_style_measure(demo_tasks, float(ds.dt), trajs.shape[1], QUALITY_TOLERANCE["driving"])
    return ds, sel, trajs, cfg, measure


def train_driving_try(ds: Any, sel: Any, trajs: np.ndarray, cfg: PecanConfig, measure: Any, seed: int,
                      progress: Optional[Progress] = None) -> tuple[Any, dict[str, int], Any]:
    """One try of the driving study model (`driving_training_set`'s inputs, model seed `seed`):
    (model, task map, decoded quality of the study's 9 x 9 grid, `study.models.quality`)."""
    model = train_pecan(trajs, sel.labels, cfg, seed=seed, label_corners=DRIVING_LABEL_CORNERS,
                        style_measure=measure,
                        progress=_report(progress, 0.05, 0.95, f"training PECAN on 24 driving demos (seed {seed})"))
    task_index = task_index_from(model, trajs, np.asarray(ds.task_ids)[sel.indices], tuple(ds.tasks))
    low, high = latent_box(model, trajs, sel.labels)
    loaded = LoadedModel(model, task_index, np.asarray(low), np.asarray(high))
    quality = decoded_quality(loaded, tuple(ds.tasks), lambda st, t: measure_driving_style(st, t, float(ds.dt)),
                              (40.0, 10.0), (100.0, 30.0), "driving")
    return model, task_index, quality


def _train_driving(path: Path, progress: Optional[Progress]) -> None:
    """Train the driving model and write checkpoint and sidecar atomically (hold its lock)."""
    if progress:
        progress(0.0, "loading the driving data set")
    ds, sel, trajs, cfg, measure = driving_training_set()
    used = DRIVING_SEED
    model, task_index, quality = train_driving_try(ds, sel, trajs, cfg, measure, used, progress)
    store.write_atomic(path, model.save)
    store.write_text_atomic(sidecar(path), json.dumps({
        **model_binding(model, path), "study_domain": "driving", "prepared_at": time.time(),
        "dataset_hash": dataset_hash(trajs, sel.labels),
        "training_indices": [int(i) for i in sel.indices], "labels": [int(x) for x in sel.labels],
        "task_index": task_index, "seed": used,
        "model_choice": "one training with the model seed above; not chosen on its decoded quality",
        "config_overrides": DRIVING_STUDY_CONFIG,
        "config": cfg.to_dict(), "decoded_quality": quality_summary(quality),
        "style_measure": {"measure": "driving max speed (km/h) and min gap (ft)", "scale": list(QUALITY_TOLERANCE["driving"])},
    }, indent=1))
    if progress:
        progress(1.0, "driving model ready")


def _train_separating(train: Callable[[int], Any], trajs: np.ndarray, task_ids: np.ndarray, tasks: tuple[str, ...],
                      seed: int, tries: int) -> tuple[Any, dict[str, int], int, float]:
    """Train with seeds seed, seed+1, … until the task encoder separates the tasks (every demo in
    its own task's latent task, one latent task per task); if none does in `tries` seeds, keep the
    model whose decoder-based task map reconstructs the demos best.

    Returns (model, task map, seed used, reconstruction MSE of the map).
    """
    best = None
    for s in range(seed, seed + tries):
        model = train(s)
        index, err = decoder_task_index(model, trajs, task_ids, tasks)
        try:
            voted = task_index_from(model, trajs, task_ids, tasks)
            if misplaced_demos(model, trajs, task_ids, voted, tasks) == 0:
                return model, index, s, err
        except ValueError:
            pass
        if best is None or err < best[3]:
            best = (model, index, s, err)
    return best


def prepare_robot_models(code: str, progress: Optional[Progress] = None, seed: int = 0, tries: int = 4,
                         requested_at: Optional[float] = None, workers: Optional[int] = None,
                         max_steps: Optional[int] = None) -> dict[str, Path]:
    """Train participant `code`'s PECAN and SeGMA on the shared demos + their Pour Coffee extremes.

    A model whose task encoder merges two tasks is retrained with the next seed (up to `tries`);
    the latent task behind each environment task is the decoder-based one-to-one map. (Use
    `study.models.prepare_robot_models`, which also drops the stale copy from the process cache.)
    Runs under the store's exclusive lock of the participant; skipped (the paths returned) when a
    concurrent request's preparation finished at or after `requested_at` (epoch s). Every file is
    written atomically, meta.json last. `workers`: processes training the two methods side by side
    (None: one per method up to the machine's cores; 1: in this process, one after the other; the
    models are the same either way). `max_steps`: cap the training steps (smoke tests only).
    """
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be an integer >= 1 (or None: one per method); got {workers!r}")
    d = robot_model_dir(code)
    store.ensure(robot_lock(code), lambda: _prepared_since(d / "meta.json", requested_at),
                 lambda: _train_robot(code, progress, seed, tries, workers, max_steps))
    return {name: d / f"{name}.pt" for name in ("pecan", "segma")}


# Each robot method's share of the preparation's progress bar (`robot_trainers`; the side-by-side
# preparation maps each worker's fraction back out of its band).
PROGRESS_BANDS = {"pecan": (0.05, 0.5), "segma": (0.5, 0.95)}


def robot_trainers(ds: Any, progress: Optional[Progress] = None, known_tasks: bool = True,
                   max_steps: Optional[int] = None) -> dict[str, Callable[[int], Any]]:
    """seed -> trained model, per robot method, on a participant's `RobotDataset`.

    PECAN trains with the measured-style term (the flange's distance to the user in torch), as
    the driving model does, so one slider position gives one distance in all three tasks; and
    with the demos' recorded tasks as its task groups (`train_pecan(task_groups=...)`): the three
    tasks lie closer together than the 20-40 cm styles spread, so k-means grouped demos by style
    for P02-P05 and the interpolation and measured terms then mixed tasks (docs/robot.md). The
    task encoder itself is still not told the tasks. `known_tasks=False`: k-means groups, as
    before (for the A/B in `benchmarks/experiments/bench_robot_study.py`). `max_steps`: cap both methods'
    training steps (smoke tests only).
    """
    trajs, ids, tasks = np.asarray(ds.trajectories), np.asarray(ds.task_ids), tuple(ds.tasks)
    n = len(tasks)
    pecan_cfg = robot_study_config(n)
    segma_cfg = SegmaConfig(n_tasks=n, style_dim=1)
    if max_steps is not None:
        pecan_cfg = pecan_cfg.replace(max_steps=max_steps)
        segma_cfg = dataclasses.replace(segma_cfg, max_steps=max_steps, min_steps=min(segma_cfg.min_steps, max_steps))
    measure = robot_style_measure([tasks[i] for i in ids], QUALITY_TOLERANCE["robot"][0])
    return {
        "pecan": (lambda s: train_pecan(trajs, np.asarray(ds.labels), pecan_cfg, seed=s,
                                        label_corners=ROBOT_LABEL_CORNERS, style_measure=measure,
                                        task_groups=ids if known_tasks else None,
                                        progress=_report(progress, *PROGRESS_BANDS["pecan"], f"training PECAN (seed {s})"))),
        "segma": (lambda s: train_segma(trajs, ids, segma_cfg, seed=s,
                                        progress=_report(progress, *PROGRESS_BANDS["segma"], f"training SeGMA (seed {s})"))),
    }


def train_robot_method(ds: Any, train: Callable[[int], Any], seed: int = 0,
                       tries: int = 4) -> tuple[Any, dict[str, int], int, float, list[Any], Any]:
    """Train one robot method as the study prepares it (`_train_separating`) and grade its slider.

    Returns (model, task map, seed used, reconstruction MSE, latent box, decoded quality).
    """
    trajs, ids, tasks = np.asarray(ds.trajectories), np.asarray(ds.task_ids), tuple(ds.tasks)
    model, index, used, err = _train_separating(train, trajs, ids, tasks, seed, tries)
    box = latent_box(model, trajs, np.asarray(ds.labels))
    loaded = LoadedModel(model, index, np.asarray(box[0]), np.asarray(box[1]))
    lo, hi = robot_style_range(tasks[0])
    quality = decoded_quality(loaded, tasks, lambda q, t: measure_robot_style(q, t), (lo,), (hi,), "robot")
    return model, index, used, err, box, quality


def _method_result(ds: Any, train: Callable[[int], Any], seed: int, tries: int, path: Path) -> dict[str, Any]:
    """Train one robot method (`train_robot_method`), write its checkpoint atomically to `path`,
    and return what meta.json records of it."""
    model, index, used, err, box, quality = train_robot_method(ds, train, seed, tries)
    store.write_atomic(path, model.save)
    return {"task_index": index, "seed": used, "reconstruction_mse": err, "latent_box": box,
            "decoded_quality": quality_summary(quality), "binding": model_binding(model, path)}


_JOB_QUEUE: Any = None  # a worker process's progress queue (`_init_worker`)


def _init_worker(queue: Any, torch_threads: int) -> None:
    """A worker's progress queue, and the parent's torch thread count: the figures computed outside
    training (latent box, decoded quality) then come out as they would in the parent, bit for bit."""
    global _JOB_QUEUE
    _JOB_QUEUE = queue
    import torch

    torch.set_num_threads(torch_threads)


def _method_job(code: str, name: str, seed: int, tries: int, path: str, max_steps: Optional[int]) -> dict[str, Any]:
    """One method's preparation in a worker process: the participant's demos rebuilt (deterministic
    from the code), progress sent to the parent as (method, fraction, message)."""
    def progress(fraction: float, message: str) -> None:
        _JOB_QUEUE.put((name, fraction, message))

    ds = build_robot_dataset(code)
    train = robot_trainers(ds, progress, max_steps=max_steps)[name]
    return _method_result(ds, train, seed, tries, Path(path))


def _train_side_by_side(code: str, names: tuple[str, ...], d: Path, progress: Optional[Progress], seed: int,
                        tries: int, max_steps: Optional[int]) -> dict[str, dict[str, Any]]:
    """Every method in its own spawned process (the networks are too small for torch's threads to
    use two cores; two processes do). Progress: the mean of the methods' fractions."""
    import concurrent.futures
    import multiprocessing
    import queue as queue_module

    import torch

    ctx = multiprocessing.get_context("spawn")
    messages = ctx.Queue()
    done = {name: 0.0 for name in names}
    latest = {name: "starting" for name in names}
    with concurrent.futures.ProcessPoolExecutor(len(names), mp_context=ctx, initializer=_init_worker,
                                                initargs=(messages, torch.get_num_threads())) as pool:
        futures = {name: pool.submit(_method_job, code, name, seed, tries, str(d / f"{name}.pt"), max_steps)
                   for name in names}
        pending = set(futures.values())
        while pending:
            _, pending = concurrent.futures.wait(pending, timeout=0.5)
            try:
                while True:
                    name, fraction, message = messages.get_nowait()
                    lo, hi = PROGRESS_BANDS.get(name, (0.0, 1.0))
                    done[name], latest[name] = min(1.0, max(0.0, (fraction - lo) / (hi - lo))), message
            except queue_module.Empty:
                pass
            if progress is not None:
                progress(0.05 + 0.9 * sum(done.values()) / len(done), " · ".join(latest.values()))
        try:
            return {name: future.result() for name, future in futures.items()}
        except concurrent.futures.process.BrokenProcessPool as exc:
            raise RuntimeError(f"a model-training process for participant {code} died (killed or out of "
                               "memory); their models are not ready (no meta.json written): prepare again") from exc


def _train_robot(code: str, progress: Optional[Progress], seed: int, tries: int, workers: Optional[int] = None,
                 max_steps: Optional[int] = None) -> None:
    """Train and write participant `code`'s robot models (hold their store lock)."""
    if progress:
        progress(0.0, "building the demonstrations")
    ds = build_robot_dataset(code)
    trajs = np.asarray(ds.trajectories)
    ids = np.asarray(ds.task_ids)
    tasks = tuple(ds.tasks)
    d = robot_model_dir(code)
    d.mkdir(parents=True, exist_ok=True)
    names = tuple(ROBOT_METHODS)
    workers = min(len(names), os.cpu_count() or 1) if workers is None else int(workers)
    if workers >= 2:
        results = _train_side_by_side(code, names, d, progress, seed, tries, max_steps)
    else:
        trainers = robot_trainers(ds, progress, max_steps=max_steps)
        results = {name: _method_result(ds, trainers[name], seed, tries, d / f"{name}.pt") for name in names}
    meta: dict[str, Any] = {"tasks": list(tasks), "styles_cm": [float(x) for x in ds.styles_cm],
                            "task_ids": [int(x) for x in ids], "study_domain": "robot", "participant": code,
                            "dataset_hash": dataset_hash(trajs, ids),
                            "style_measure": {"pecan": {"measure": "robot flange distance to the user (cm)",
                                                        "scale": list(QUALITY_TOLERANCE["robot"])}},
                            "task_groups": {"pecan": "the recorded task of every demo"}}
    for key in ("task_index", "seed", "reconstruction_mse", "latent_box", "decoded_quality"):
        meta["seeds" if key == "seed" else key] = {name: results[name][key] for name in names}
    meta["models"] = {name: results[name]["binding"] for name in names}
    meta["prepared_at"] = time.time()
    store.write_text_atomic(d / "meta.json", json.dumps(meta, indent=1))
    if progress:
        progress(1.0, "models ready")
