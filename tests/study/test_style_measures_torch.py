"""The environments' differentiable style measures (PECAN's measured-style term) against the
measures the study and the benchmark grade with."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pecan.preprocessing import interpolation_matrix
from study.envs.driving_scene import TASKS
from study.envs.driving_style import MEASURE_STEPS, driving_style_measure, measure_style, measure_style_torch


@pytest.fixture(scope="module")
def driving():
    from study.datasets.driving import load_or_build_driving_dataset

    return load_or_build_driving_dataset()


def test_the_torch_driving_measure_equals_the_numpy_one(driving) -> None:
    states = np.asarray(driving.states)
    for k, task in enumerate(driving.tasks):
        rows = np.flatnonzero(np.asarray(driving.task_ids) == k)[::6]
        ref = np.array([measure_style(states[i], task, driving.dt) for i in rows])
        got = measure_style_torch(torch.tensor(states[rows]), task, driving.dt).numpy()
        np.testing.assert_allclose(got, ref, atol=1e-4)


def test_the_training_measure_at_the_decoder_steps_matches_the_full_length_one(driving) -> None:
    # A decoded trajectory is the decoder's 30 steps linearly resampled: measuring those 30 steps
    # (the measure refines between them) gives what the study measures on the full trajectory.
    states = np.asarray(driving.states)
    n = states.shape[1]
    down, up = interpolation_matrix(n, MEASURE_STEPS), interpolation_matrix(MEASURE_STEPS, n)
    tasks = [driving.tasks[t] for t in driving.task_ids]
    measure = driving_style_measure(tasks, driving.dt, n, (15.0, 5.0))
    for k, task in enumerate(driving.tasks):
        rows = np.flatnonzero(np.asarray(driving.task_ids) == k)[::8]
        coarse = np.einsum("lt,ntd->nld", down, states[rows])
        full = np.array([measure_style(up @ c, task, driving.dt) for c in coarse])
        got = measure.fn(torch.tensor(coarse), task).numpy()
        np.testing.assert_allclose(got, full, atol=0.6)  # ft / km/h; measured max 0.2


def test_overlapping_cars_get_a_negative_gap_with_a_gradient() -> None:
    t = np.arange(40) * 0.2
    auto = np.stack([10.0 * t, np.zeros_like(t)], axis=1)
    other = np.stack([10.0 * t + 3.0, np.zeros_like(t)], axis=1)  # 3 m apart: the 5 m cars overlap
    states = torch.tensor(np.concatenate([auto, other], axis=1)[None], requires_grad=True)
    gap = measure_style_torch(states, TASKS[0], 0.2)[0, 1]
    assert gap.item() < 0 and measure_style(states.detach().numpy()[0], TASKS[0], 0.2)[1] == 0.0
    gap.backward()
    assert torch.count_nonzero(states.grad).item() > 0


def test_the_torch_robot_measure_equals_pybullets() -> None:
    from study.datasets.robot import build_robot_dataset
    from study.envs.robot import ee_path_cm
    from study.envs.robot import measure_style as robot_measure
    from study.envs.robot_style_torch import flange_positions, measure_style_torch as robot_torch

    ds = build_robot_dataset("P01")
    paths = np.asarray(ds.trajectories)
    np.testing.assert_allclose(flange_positions(torch.tensor(paths[0])).numpy() * 100.0, ee_path_cm(paths[0]), atol=1e-5)
    ref = np.array([robot_measure(p, ds.tasks[t]) for p, t in zip(paths, ds.task_ids)])
    np.testing.assert_allclose(robot_torch(torch.tensor(paths), "any")[:, 0].numpy(), ref, atol=1e-4)
