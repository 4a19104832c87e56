"""Driving tasks on highway-env: a styled driver, style measurement from states, rendering.

Public API (see docs/driving.md and docs/CONTRACTS.md):

* ``TASKS``, ``SPEED_RANGE_KMH``, ``GAP_RANGE_FT``, ``DT_S``, ``N_STEPS``, ``DURATION_S``;
* ``generate_trajectory(task, speed_kmh, gap_ft, seed=0) -> DrivingTrajectory``;
* ``measure_style(states, task, dt) -> (max_speed_kmh, min_gap_ft)``;
* ``render_trajectory(states, task, dt, fmt="gif") -> bytes``.

The implementation is split by job: ``driving_scene`` (geometry, units, validation),
``driving_control`` (the longitudinal controller), ``driving_sim`` (the scripted scenarios),
``driving_style`` (measurement) and ``driving_render`` (animations).
"""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")  # before anything imports pygame

from study.envs.driving_render import render_trajectory  # noqa: E402
from study.envs.driving_scene import (  # noqa: E402
    CAR_LENGTH_M,
    CAR_WIDTH_M,
    DT_S,
    DURATION_S,
    GAP_RANGE_FT,
    N_STEPS,
    SPEED_RANGE_KMH,
    TASKS,
    bumper_distance_m,
)
from study.envs.driving_sim import DrivingTrajectory, generate_trajectory  # noqa: E402
from study.envs.driving_style import measure_style  # noqa: E402

__all__ = [
    "CAR_LENGTH_M",
    "CAR_WIDTH_M",
    "DT_S",
    "DURATION_S",
    "GAP_RANGE_FT",
    "N_STEPS",
    "SPEED_RANGE_KMH",
    "TASKS",
    "DrivingTrajectory",
    "bumper_distance_m",
    "generate_trajectory",
    "measure_style",
    "render_trajectory",
]
