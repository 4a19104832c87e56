"""Read the cached study models into the engine's resources (models, measures, backend, pools)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from pecan.methods import load_model
from study.datasets.driving import load_or_build_driving_dataset
from study.engine.resources import DrivingResources, LoadedModel, RobotResources
from study.envs import robot
from study.envs.driving import measure_style as driving_measure
from study.envs.robot_backend import SimulatedRobotBackend
from study.models.config import ROBOT_METHODS
from study.models.latent_box import latent_box
from study.models.paths import driving_model_path, robot_model_dir, sidecar
from study.models.training import ensure_driving_model
from study.preference import driving_pool, learned_behaviour


def load_driving_resources(features: str = "linear") -> DrivingResources:
    """The cached driving model (trained on first use), the measure and the APReL pools built with
    the feature map `features` (see `study.preference`)."""
    path = ensure_driving_model()
    try:
        meta = json.loads(sidecar(path).read_text())
        model = load_model(path)
    except (ValueError, OSError, KeyError) as exc:  # a stale or damaged cache: train it again, once
        print(f"retraining the cached driving model ({exc})")
        path = ensure_driving_model(force=True)
        meta = json.loads(sidecar(path).read_text())
        model = load_model(path)
    ds = load_or_build_driving_dataset()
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
    """One cached robot model with its task map and latent box (models cached before the box was
    recorded in meta.json decode the slider value as it is)."""
    box = meta.get("latent_box", {}).get(method)
    low, high = (np.asarray(box[0]), np.asarray(box[1])) if box else (None, None)
    return LoadedModel(load_model(d / f"{method}.pt"), meta["task_index"][method], low, high)


def load_robot_resources(code: str) -> RobotResources:
    """Participant `code`'s robot models (ValueError if not prepared), measure and backend."""
    if not robot_models_ready(code):
        raise ValueError(f"the robot models of participant {code!r} are not prepared yet (experimenter console: Prepare models)")
    d = robot_model_dir(code)
    meta = json.loads((d / "meta.json").read_text())
    styles = np.asarray(meta["styles_cm"], dtype=np.float64)
    ids = np.asarray(meta["task_ids"])
    return RobotResources(
        models={m: _robot_model(d, meta, m) for m in ROBOT_METHODS},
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
