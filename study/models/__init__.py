"""The study's trained models: configs, training, the on-disk cache and loading the engine's resources.

One job per module:
- `study.models.config`: the study model settings (`DRIVING_STUDY_CONFIG`, `ROBOT_STUDY_CONFIG`,
  seeds, the methods per domain);
- `study.models.paths`: where the models are cached (`$PECAN_STUDY_MODELS_DIR`, else `data/models`);
- `study.models.task_map`: which latent task is which environment task;
- `study.models.latent_box`: the box the interface's [-1, 1]^d is mapped onto;
- `study.models.training`: train and cache the driving PECAN and the robot PECAN/SeGMA;
- `study.models.loading`: read a cache into `DrivingResources` / `RobotResources`;
- `study.models.quality`: the decoded quality a participant will meet, recorded at preparation;
- `study.models.cache`: the per-process cache of loaded resources (`load_resources`, `clear_cache`).

Test fakes live with the tests (tests/study/fakes.py). Progress callbacks get (fraction, message).
"""

from pathlib import Path
from typing import Optional

from study.models import training
from study.models.cache import clear_cache, forget_robot, load_resources
from study.models.config import DRIVING_STUDY_CONFIG, ROBOT_METHODS, ROBOT_STUDY_CONFIG, driving_study_config
from study.models.latent_box import latent_box
from study.models.loading import load_driving_resources, load_robot_resources, robot_models_ready, stored_quality
from study.models.paths import driving_model_path, models_dir, robot_model_dir
from study.models.task_map import decoder_task_index, task_index_from
from study.models.training import Progress, cached_driving_model_is_current, ensure_driving_model

__all__ = [
    "DRIVING_STUDY_CONFIG", "ROBOT_METHODS", "ROBOT_STUDY_CONFIG", "cached_driving_model_is_current",
    "clear_cache", "decoder_task_index", "forget_robot", "driving_model_path", "driving_study_config", "ensure_driving_model",
    "latent_box", "load_driving_resources", "load_resources", "load_robot_resources", "models_dir",
    "prepare_robot_models", "robot_model_dir", "robot_models_ready", "stored_quality", "task_index_from",
]


def prepare_robot_models(code: str, progress: Optional[Progress] = None, seed: int = 0, tries: int = 4,
                         requested_at: Optional[float] = None, workers: Optional[int] = None,
                         max_steps: Optional[int] = None) -> dict[str, Path]:
    """Train participant `code`'s robot PECAN and SeGMA (`study.models.training.prepare_robot_models`;
    skipped if a preparation finished at or after `requested_at`) and drop their stale copy from
    the process cache. `workers`, `max_steps`: as there."""
    paths = training.prepare_robot_models(code, progress, seed=seed, tries=tries, requested_at=requested_at,
                                          workers=workers, max_steps=max_steps)
    forget_robot(code)
    return paths
