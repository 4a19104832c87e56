"""The settings of the study's models: what the participants' interfaces decode with.

Both study model configs live here, together: `DRIVING_STUDY_CONFIG` (driving and follow-up
studies) and `ROBOT_STUDY_CONFIG` (robot study). A cached driving model trained under other
settings is retrained (`study.models.training.cached_driving_model_is_current`).
"""

from __future__ import annotations

from typing import Any

from pecan import PecanConfig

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


def driving_study_config(n_tasks: int) -> PecanConfig:
    """The full PecanConfig of the driving study model: the library defaults + DRIVING_STUDY_CONFIG."""
    return PecanConfig(n_tasks=n_tasks, style_dim=2, **DRIVING_STUDY_CONFIG)


def robot_study_config(n_tasks: int) -> PecanConfig:
    """The PecanConfig of a participant's robot PECAN: the library defaults + ROBOT_STUDY_CONFIG."""
    return PecanConfig(n_tasks=n_tasks, style_dim=1, **ROBOT_STUDY_CONFIG)
