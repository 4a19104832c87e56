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

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from study.envs.driving_scene import (
    HEADINGS_RAD,
    FT_TO_M,
    KMH_TO_MS,
    bumper_distance_m,
    car_boxes,
    check_dt,
    check_states,
    check_task,
)

if TYPE_CHECKING:
    from pecan.measured import StyleMeasure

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


def measure_style_torch(states: "torch.Tensor", task: str, dt: float, refine: bool = True) -> "torch.Tensor":
    """`measure_style` for a batch in torch, differentiable in ``states``: (B, T, 4) m -> (B, 2)
    (max speed km/h, min bumper distance ft), for PECAN's measured-style term
    (`pecan.measured`). Same refinement, smoothing and extremes as `measure_style`, except that
    overlapping cars give a negative distance (minus the penetration depth) instead of 0, so a
    collision has a gradient out of it; on trajectories without overlap the two agree.
    ``refine=False`` skips the interpolation to ``FINE_DT_S`` (cheaper on a coarse trajectory
    that is piecewise linear anyway, as a decoded one is; a close approach between two samples
    is then missed).
    """
    import torch

    from pecan.preprocessing import interpolation_matrix

    check_task(task)
    dt = check_dt(dt)
    k = int(np.ceil(dt / FINE_DT_S - 1e-9))
    if k > 1 and refine:
        n = states.shape[-2]
        w = torch.as_tensor(interpolation_matrix(n, (n - 1) * k + 1), dtype=states.dtype)
        states, dt = torch.einsum("ft,btd->bfd", w, states), dt / k
    win = smoothing_window(dt, states.shape[-2])
    if win > 1:
        csum = torch.cumsum(torch.nn.functional.pad(states, (0, 0, 1, 0)), dim=-2)
        states = (csum[:, win:] - csum[:, :-win]) / win
    step = states[:, 1:, 0:2] - states[:, :-1, 0:2]
    speed = torch.sqrt((step**2).sum(-1) + 1e-12).amax(dim=-1) / dt / KMH_TO_MS
    h_auto, h_other = HEADINGS_RAD[task]
    half_a = torch.as_tensor(_half_extent(h_auto), dtype=states.dtype)
    half_o = torch.as_tensor(_half_extent(h_other), dtype=states.dtype)
    sep = (states[..., 2:4] - states[..., 0:2]).abs() - half_a - half_o  # (B, T, 2), > 0: apart
    outside = torch.sqrt((torch.relu(sep) ** 2).sum(-1) + 1e-12) - 1e-6
    inside = torch.clamp(sep.amax(dim=-1), max=0.0)
    gap = (outside + inside).amin(dim=-1) / FT_TO_M
    return torch.stack([speed, gap], dim=-1)


def _half_extent(heading_rad: float) -> np.ndarray:
    """Half length and width of a car's axis-aligned rectangle along (x, y), m."""
    return car_boxes(np.zeros(2), heading_rad)[2:]


# The measured-style term measures decoded trajectories at the decoder's 30 resampled steps; the
# measure's own refinement then interpolates between them as the decoded trajectory does.
MEASURE_STEPS = 30


def driving_style_measure(tasks: Sequence[str], dt: float, n_steps: int,
                          tolerance: Sequence[float]) -> StyleMeasure:
    """The driving measure as a `pecan.measured.StyleMeasure` for `train_pecan`.

    tasks: the task name of each training trajectory (it fixes the cars' headings the gap
    needs; PECAN's task encoder never sees it); dt (s) and n_steps: the training trajectories'
    time step and length; tolerance: (km/h, ft) the study's "same style" tolerance, the unit the
    term's differences are measured in.
    """
    from pecan.measured import StyleMeasure

    coarse_dt = check_dt(dt) * (int(n_steps) - 1) / (MEASURE_STEPS - 1)
    return StyleMeasure(
        fn=lambda states, task: measure_style_torch(states, task, coarse_dt),
        context=[str(t) for t in tasks], scale=[float(x) for x in tolerance], steps=MEASURE_STEPS,
    )
