"""Read the cached study models into the engine's resources (models, measures, backend, pools)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from pecan.config import PecanConfig, canonical_dict
from pecan.methods import load_model
from study.datasets.driving import load_or_build_driving_dataset
from study.engine.resources import DrivingResources, LoadedModel, RobotResources
from study.envs import robot
from study.envs.driving import measure_style as driving_measure
from study.envs.robot_backend import SimulatedRobotBackend
from study.models.config import ROBOT_METHODS
from study.models.latent_box import latent_box
from study.models.paths import driving_model_path, robot_model_dir, sidecar
from study.models import store
from study.models.training import DRIVING_LOCK, dataset_hash, ensure_driving_model, file_sha256, model_method, robot_lock
from study.preference import driving_pool, learned_behaviour


class ModelMismatch(ValueError):
    """A checkpoint does not belong to the condition it is loaded for (never retrained over: the
    experimenter must look at what was swapped)."""


def _json(value: Any) -> Any:
    return json.loads(json.dumps(value))


def _comparable(config: Any, stored: Any) -> tuple[Any, Any]:
    """A model's config and a recorded one in one form: PECAN's flat (sidecars written before the
    config's groups hold the flat form, later ones the grouped form), other families' as stored."""
    if isinstance(config, PecanConfig):
        return config.flat_dict(), canonical_dict(stored)
    return _json(config.to_dict()), stored


def check_binding(path: Path, model: Any, recorded: Any, method: str, where: str) -> None:
    """Refuse (ModelMismatch) a checkpoint whose stored method, config or file hash differs from
    what its sidecar recorded for `method`; ValueError if the sidecar predates the binding."""
    if not isinstance(recorded, dict) or not {"method", "model_config", "sha256"} <= set(recorded):
        raise ValueError(f"{where} does not record the method, config and hash of {path.name} "
                         "(prepared before models were bound to their condition); prepare the models again")
    found = model_method(model)
    if recorded["method"] != method or found != method:
        raise ModelMismatch(f"{path} holds a {found!r} model but is loaded as the {method!r} model "
                            f"({where} records {recorded['method']!r}); refusing to run it")
    config, stored = _comparable(model.config, recorded["model_config"])
    # a setting the sidecar lacks was added to the software after it was written: the checkpoint
    # loader filled it in (with the value that training had, e.g. PAPER_LOSSES), nothing to compare
    config = {k: v for k, v in config.items() if k in stored}
    if config != stored:
        diff = sorted(k for k in set(config) | set(stored) if config.get(k) != stored.get(k))
        raise ModelMismatch(f"{path} was trained with another config than {where} records "
                            f"(differs in {', '.join(diff)}); refusing to run it")
    digest = file_sha256(path)
    if digest != recorded["sha256"]:
        raise ModelMismatch(f"{path} is not the checkpoint {where} was written for (file hash "
                            f"{digest[:12]}…, recorded {recorded['sha256'][:12]}…); refusing to run it")


def _check_domain(meta: dict[str, Any], domain: str, where: str) -> None:
    found = meta.get("study_domain")
    if found is None:
        raise ValueError(f"{where} does not record its study domain (prepared before models were bound "
                         "to their condition); prepare the models again")
    if found != domain:
        raise ModelMismatch(f"{where} holds {found!r} models, not models of the {domain!r} study; refusing to run them")


def _load_driving(path: Path) -> tuple[dict[str, Any], Any]:
    with store.locked(DRIVING_LOCK, shared=True):  # never an old sidecar with a new checkpoint
        meta = json.loads(sidecar(path).read_text())
        _check_domain(meta, "driving", str(sidecar(path)))
        model = load_model(path)
        check_binding(path, model, meta, "pecan", str(sidecar(path)))
    return meta, model


def load_driving_resources(features: str = "linear") -> DrivingResources:
    """The cached driving model (trained on first use), the measure and the APReL pools built with
    the feature map `features` (see `study.preference`).

    A checkpoint that is not the one its sidecar binds (another method, config, file or training
    data) is refused with `ModelMismatch`; a damaged or pre-binding cache is retrained once."""
    path = ensure_driving_model()
    seen = time.time()
    try:
        meta, model = _load_driving(path)
    except ModelMismatch:
        raise
    except (ValueError, OSError, KeyError) as exc:  # a stale or damaged cache: train it again, once
        print(f"retraining the cached driving model ({exc})")
        path = ensure_driving_model(force=True, requested_at=seen)  # unless another server just did
        meta, model = _load_driving(path)
    ds = load_or_build_driving_dataset()
    idx = meta["training_indices"]
    found = dataset_hash(np.asarray(ds.states)[idx], np.asarray(meta["labels"]))
    if found != meta.get("dataset_hash"):
        raise ModelMismatch(f"{path} was trained on another driving data set (hash {str(meta.get('dataset_hash'))[:12]}…) "
                            f"than the one loaded now ({found[:12]}…); delete it and its .json to train it again, or restore its data set")
    tasks = tuple(ds.tasks)
    low, high = latent_box(model, np.asarray(ds.states)[meta["training_indices"]], np.asarray(meta["labels"]))
    return DrivingResources(
        models={"pecan": LoadedModel(model, {t: int(i) for t, i in meta["task_index"].items()},
                                     np.asarray(low), np.asarray(high))},
        measure=driving_measure, dt=float(ds.dt),
        demo_styles=np.asarray(ds.commanded, dtype=np.float64)[meta["training_indices"]],
        pools={t: driving_pool(ds, t, features=features) for t in tasks},
        dataset_states=np.asarray(ds.states), dataset_styles=np.asarray(ds.measured, dtype=np.float64),
        learned_behaviour=learned_behaviour,
    )


def robot_models_ready(code: str) -> bool:
    """Whether both robot models of participant `code` are trained and cached."""
    d = robot_model_dir(code)
    return all((d / f"{m}.pt").is_file() for m in ROBOT_METHODS) and (d / "meta.json").is_file()


def _robot_model(d: Path, meta: dict[str, Any], method: str) -> LoadedModel:
    """One cached robot model with its task map and latent box, checked against the binding in
    meta.json (ModelMismatch if `<method>.pt` is not the model meta.json records)."""
    box = meta.get("latent_box", {}).get(method)
    low, high = (np.asarray(box[0]), np.asarray(box[1])) if box else (None, None)
    path = d / f"{method}.pt"
    model = load_model(path)
    check_binding(path, model, (meta.get("models") or {}).get(method), method, str(d / "meta.json"))
    return LoadedModel(model, meta["task_index"][method], low, high)


def load_robot_resources(code: str) -> RobotResources:
    """Participant `code`'s robot models (ValueError if not prepared), measure and backend.

    Refused (`ModelMismatch`, naming both) when the folder's models were prepared for another
    participant or study, or a checkpoint is not the one meta.json binds (e.g. pecan.pt and
    segma.pt swapped)."""
    with store.locked(robot_lock(code), shared=True):  # waits for a preparation in progress
        if not robot_models_ready(code):
            raise ValueError(f"the robot models of participant {code!r} are not prepared yet (experimenter console: Prepare models)")
        d = robot_model_dir(code)
        meta = json.loads((d / "meta.json").read_text())
        where = str(d / "meta.json")
        _check_domain(meta, "robot", where)
        if meta.get("participant") != code:
            raise ModelMismatch(f"{where} holds the models of participant {meta.get('participant')!r}, "
                                f"not of {code!r}; refusing to run them (prepare {code!r}'s models)")
        loaded = {m: _robot_model(d, meta, m) for m in ROBOT_METHODS}
    styles = np.asarray(meta["styles_cm"], dtype=np.float64)
    ids = np.asarray(meta["task_ids"])
    return RobotResources(
        models=loaded,
        measure=robot.measure_style, backend=SimulatedRobotBackend(), style_range=robot.style_range,
        demo_styles={t: styles[ids == k] for k, t in enumerate(meta["tasks"])},
    )


def stored_quality(domain: str, code: str) -> dict[str, dict[str, Any] | None]:
    """method -> the decoded quality recorded when the model was prepared (None: not recorded)."""
    try:
        if domain == "robot":
            meta = json.loads((robot_model_dir(code) / "meta.json").read_text())
            recorded = meta.get("decoded_quality", {})
            return {m: recorded.get(m) for m in ROBOT_METHODS}
        meta = json.loads(sidecar(driving_model_path()).read_text())
        return {"pecan": meta.get("decoded_quality")}
    except (OSError, ValueError):
        return {}
