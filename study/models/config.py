"""The settings of the study's models: what the participants' interfaces decode with.

Both study model configs live here, together: `DRIVING_STUDY_CONFIG` (driving and follow-up
studies) and `ROBOT_STUDY_CONFIG` (robot study). A cached driving model trained under other
settings is retrained (`study.models.training.cached_driving_model_is_current`).
"""

from __future__ import annotations

from typing import Any

from pecan import PecanConfig

DRIVING_SEED = 0  # seed of the driving training-set selection and of the one PECAN training
# The driving model is trained once, with model seed DRIVING_SEED; its restarts are picked by their
# training loss inside `train_pecan`. It is not chosen on the decoded quality of the study's grid
# (what the console then reports): until issue 32 it was retrained with seeds 0, 1, ... (up to 8)
# until the grid met the console's floors, which selected on the figure it reported. The console
# shows the model's figures as they are and warns below a floor (`study.models.quality`).
N_RANDOM_PER_TASK = 8  # user study: 8 extremes + 16 random demos (SPEC §4)
# PecanConfig overrides of the study models: none. The participants' models are the library
# default trained on the study's data (issue: "one model behind the app"). The overrides they
# had (driving: tanh, 3000 steps, pooled style input, the paper's losses; robot: 400 steps)
# decoded clicks that disagreed across tasks: on the follow-up's 24 demos, 15 % of a 9 x 9 grid
# agreed within 15 km/h / 5 ft against 0.68 (3 seeds) for the default; robot slider positions
# agreeing within 2 cm across the 3 tasks, participants P01-P03: 0.35 / 0.12 / 0.00 against
# 1.00 / 0.35 / 0.06 (docs/pecan.md, "Where users click"). A future override needs a measurement.
DRIVING_STUDY_CONFIG: dict[str, Any] = {}
ROBOT_STUDY_CONFIG: dict[str, Any] = {}
ROBOT_METHODS = ("pecan", "segma")


def driving_study_config(n_tasks: int) -> PecanConfig:
    """The full PecanConfig of the driving study model: the library defaults + DRIVING_STUDY_CONFIG."""
    return PecanConfig(n_tasks=n_tasks, style_dim=2, **DRIVING_STUDY_CONFIG)


def robot_study_config(n_tasks: int) -> PecanConfig:
    """The PecanConfig of a participant's robot PECAN: the library defaults + ROBOT_STUDY_CONFIG."""
    return PecanConfig(n_tasks=n_tasks, style_dim=1, **ROBOT_STUDY_CONFIG)
