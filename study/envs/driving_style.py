"""Measure a driving style from states alone: (max speed in km/h, min bumper distance in ft).

Works for generated and for decoded (model-output, noisy, possibly resampled) trajectories:

1. a coarse trajectory (``dt`` > ``FINE_DT_S``, e.g. one resampled to 30 steps) is first linearly
   interpolated to a step of at most ``FINE_DT_S``: this changes no finite-difference speed, and it
   recovers the closest approach of a car that passes between two samples;
2. both cars' positions are lightly smoothed by a centred moving average over about
   ``SMOOTHING_S`` seconds (an odd number of samples; none when ``dt`` is that coarse already);
   only the fully covered samples are kept, so a straight constant-speed segment is unchanged;
3. max speed = the largest forward-difference speed ``|p[k+1] - p[k]| / dt`` of the auto car;
4. min gap = the smallest Euclidean distance between the nearest points of the two cars'
   rectangles (``driving_scene.bumper_distance_m``; lengths and headings fixed by the task).

The scripted driver holds its max speed and its gap for seconds, so smoothing does not bias
generated trajectories; on noisy ones it removes most of the upward (speed) and downward (gap)
bias that single-sample extremes of noise would give.
"""

from __future__ import annotations

import numpy as np

from study.envs.driving_scene import (
    FT_TO_M,
    KMH_TO_MS,
    bumper_distance_m,
    check_dt,
    check_states,
    check_task,
)

SMOOTHING_S = 1.0
FINE_DT_S = 0.2


def _refine(states: np.ndarray, dt: float) -> tuple[np.ndarray, float]:
    """Linearly interpolate to a time step of at most ``FINE_DT_S`` (unchanged if already fine)."""
    k = int(np.ceil(dt / FINE_DT_S - 1e-9))
    if k <= 1:
        return states, dt
    t = np.arange(states.shape[0], dtype=np.float64)
    tf = np.arange((states.shape[0] - 1) * k + 1) / k
    return np.stack([np.interp(tf, t, states[:, j]) for j in range(4)], axis=1), dt / k


def smoothing_window(dt: float, n_steps: int) -> int:
    """Odd moving-average length (samples) for time step ``dt`` (s), at most a third of the steps."""
    w = int(round(SMOOTHING_S / dt))
    w = w if w % 2 else w - 1
    while w > 1 and 3 * w > n_steps:
        w -= 2
    return max(w, 1)


def _smooth(states: np.ndarray, w: int) -> np.ndarray:
    if w == 1:
        return states
    kernel = np.ones(w) / w
    return np.stack([np.convolve(states[:, j], kernel, mode="valid") for j in range(4)], axis=1)


def measure_style(states: np.ndarray, task: str, dt: float) -> tuple[float, float]:
    """Style of a trajectory: (max speed of the auto car in km/h, min bumper distance in ft).

    ``states`` is (T, 4) ``[x_auto, y_auto, x_other, y_other]`` in metres every ``dt`` seconds.
    Raises ``ValueError`` for an unknown task, a bad ``dt``, a wrong shape, NaN/inf or a step faster
    than 200 km/h.
    """
    check_task(task)
    dt = check_dt(dt)
    arr, dt = _refine(check_states(states, dt), dt)
    smooth = _smooth(arr, smoothing_window(dt, arr.shape[0]))
    step_m = np.linalg.norm(np.diff(smooth[:, 0:2], axis=0), axis=1)
    max_speed_kmh = float(step_m.max() / dt / KMH_TO_MS)
    min_gap_ft = float(bumper_distance_m(smooth, task).min() / FT_TO_M)
    return max_speed_kmh, min_gap_ft
