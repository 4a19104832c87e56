"""The environments' differentiable style measures (PECAN's measured-style term) against the
measures the study and the benchmark grade with."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pecan.preprocessing import interpolation_matrix
from study.envs.driving_scene import TASKS
from study.envs.driving_style import (
    GAP_SLACK_M, MEASURE_STEPS, driving_style_measure, measure_path_torch, measure_style, measure_style_torch,
    path_min_gap,
)
from study.envs.driving_scene import FT_TO_M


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


def _knots_and_study(states: np.ndarray, task: str, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """States resampled to the decoder's knots, and the study's measure of their resampling back
    to the full length (what the study measures on a decoded trajectory)."""
    n = states.shape[1]
    down, up = interpolation_matrix(n, MEASURE_STEPS), interpolation_matrix(MEASURE_STEPS, n)
    knots = np.einsum("lt,ntd->nld", down, states)
    return knots, np.array([measure_style(up @ c, task, dt) for c in knots])


def test_the_training_measure_on_the_decoder_knots_equals_the_studys_measure(driving) -> None:
    # A decoded trajectory is the decoder's 30 knots linearly resampled: the training measure
    # sees the knots and measures that path exactly; the study samples it every 0.2 s.
    states = np.asarray(driving.states)
    tasks = [driving.tasks[t] for t in driving.task_ids]
    measure = driving_style_measure(tasks, driving.dt, states.shape[1], (15.0, 5.0))
    assert measure.steps == MEASURE_STEPS
    for k, task in enumerate(driving.tasks):
        rows = np.flatnonzero(np.asarray(driving.task_ids) == k)[::4]
        knots, study = _knots_and_study(states[rows], task, driving.dt)
        got = measure.fn(torch.tensor(knots), task).numpy()
        np.testing.assert_allclose(got[:, 0], study[:, 0], atol=1e-6)  # km/h: exact
        # ft: continuous, so never above the study's sampled minimum; measured max 0.014 below
        assert np.all(got[:, 1] <= study[:, 1] + 1e-6)
        np.testing.assert_allclose(got[:, 1], study[:, 1], atol=0.05)


def test_the_training_measure_stays_close_to_the_studys_on_noisy_paths(driving) -> None:
    # Decoded trajectories are noisy: the knots with 1 m of noise (the study's 1 s smoothing
    # matters there, and the training measure smooths as the study does). Measured: speed exact,
    # gap 0-0.41 ft below the study's.
    states = np.asarray(driving.states)
    rng = np.random.default_rng(0)
    for k, task in enumerate(driving.tasks):
        rows = np.flatnonzero(np.asarray(driving.task_ids) == k)[::4]
        n = states.shape[1]
        knots = np.einsum("lt,ntd->nld", interpolation_matrix(n, MEASURE_STEPS), states[rows])
        knots = knots + rng.normal(0.0, 1.0, knots.shape)
        up = interpolation_matrix(MEASURE_STEPS, n)
        study = np.array([measure_style(up @ c, task, driving.dt) for c in knots])
        got = measure_path_torch(torch.tensor(knots), task, driving.dt * (n - 1) / (MEASURE_STEPS - 1), n,
                                 driving.dt).numpy()
        np.testing.assert_allclose(got[:, 0], study[:, 0], atol=1e-6)
        gap = np.maximum(got[:, 1], 0.0)  # the study reports overlap as 0
        assert np.all(gap <= study[:, 1] + 1e-6) and np.all(gap >= study[:, 1] - 0.6)


def test_training_with_the_driving_measure_is_deterministic(driving) -> None:
    from pecan import PecanConfig, train_pecan
    from study.datasets.driving import LABEL_CORNERS, select_training_set

    sel = select_training_set(driving, 0, n_random_per_task=2)
    states = np.asarray(driving.states)[sel.indices]
    tasks = [driving.tasks[t] for t in np.asarray(driving.task_ids)[sel.indices]]
    measure = driving_style_measure(tasks, driving.dt, states.shape[1], (15.0, 5.0))
    cfg = PecanConfig(n_tasks=2, style_dim=2, max_steps=15, n_restarts=2, measure_weight=1e-3)
    a, b = (train_pecan(states, sel.labels, cfg, seed=4, label_corners=LABEL_CORNERS, style_measure=measure)
            for _ in range(2))
    plain = train_pecan(states, sel.labels, cfg, seed=4, label_corners=LABEL_CORNERS)
    z = np.array([[0.2, -0.5]])
    np.testing.assert_array_equal(a.decode(z), b.decode(z))
    assert a.info.restart_losses == b.info.restart_losses
    assert not np.allclose(a.decode(z), plain.decode(z))


def _highway_pass(lateral_m: float) -> torch.Tensor:
    """Highway knots 2 s apart: the auto car at 10 m/s, the other car 15 m behind it at knot 4 and
    15 m ahead of it at knot 5 (it passes `lateral_m` to the side between two knots)."""
    t = np.arange(10) * 2.0
    auto = np.stack([10.0 * t, np.zeros_like(t)], axis=1)
    other = auto + np.array([[-15.0, lateral_m]] * 5 + [[15.0, lateral_m]] * 5)
    return torch.tensor(np.concatenate([auto, other], axis=1)[None], requires_grad=True)


def test_a_car_that_passes_through_the_other_between_two_knots_is_measured_overlapping() -> None:
    # The failure a sampled measure invites: every knot 10 m apart, the cars collide in between.
    states = _highway_pass(0.5)
    gap = measure_path_torch(states, "highway", 2.0)[0, 1]
    assert gap.item() == pytest.approx(-1.5 / FT_TO_M, abs=0.05)  # 2 m wide cars, 0.5 m apart: 1.5 m deep
    gap.backward()
    assert torch.count_nonzero(states.grad).item() > 0  # a gradient out of the collision
    # A measure of the knots alone sees a wide gap: 15 m minus the 5 m length
    knots_only = measure_style_torch(states.detach(), "highway", 2.0, refine=False)[0, 1]
    assert knots_only.item() > 20.0


def test_a_car_that_passes_beside_the_other_between_two_knots_is_measured_at_its_closest() -> None:
    gap = measure_path_torch(_highway_pass(5.0), "highway", 2.0)[0, 1]
    assert gap.item() == pytest.approx(3.0 / FT_TO_M, abs=1e-4)  # 5 m apart, minus 2 m of width


def test_the_exact_path_gap_is_the_minimum_of_a_dense_sampling() -> None:
    rng = np.random.default_rng(3)
    rel = torch.tensor(np.cumsum(rng.normal(0.0, 3.0, (300, 40, 2)), axis=1))
    half = np.array([5.0, 2.0])
    got = path_min_gap(rel, half).numpy()
    t = np.linspace(0.0, 1.0, 4001)
    a, b = rel[:, :-1].numpy(), np.diff(rel.numpy(), axis=1)
    sep = np.abs(a[:, :, None] + t[None, None, :, None] * b[:, :, None]) - half
    dense = (np.hypot(*np.maximum(sep, 0.0).transpose(3, 0, 1, 2)) + np.minimum(sep.max(-1), 0.0)).min(axis=(1, 2))
    assert np.all(got <= dense + 1e-6)  # never above a sampled minimum
    assert np.all(got >= dense - GAP_SLACK_M - 0.01)  # and within the slack of it (0.01: sampling)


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
    from study.envs.robot_style_torch import flange_positions, flange_positions_entrywise, measure_style_torch as robot_torch

    ds = build_robot_dataset("P01")
    paths = np.asarray(ds.trajectories)
    np.testing.assert_allclose(flange_positions(torch.tensor(paths[0])).numpy() * 100.0, ee_path_cm(paths[0]), atol=1e-5)
    np.testing.assert_allclose(flange_positions_entrywise(torch.tensor(paths[0])).numpy() * 100.0, ee_path_cm(paths[0]), atol=1e-5)
    ref = np.array([robot_measure(p, ds.tasks[t]) for p, t in zip(paths, ds.task_ids)])
    np.testing.assert_allclose(robot_torch(torch.tensor(paths), "any")[:, 0].numpy(), ref, atol=1e-4)


def test_the_robot_measures_gradient_is_the_dense_minimums() -> None:
    # The closest point is found without gradient and measured again with it: the same value and
    # gradient as autograd through the minimum over the whole dense path.
    from study.datasets.robot import build_robot_dataset
    from study.envs import robot_geometry as geo
    from study.envs.robot import SUBSTEPS
    from study.envs.robot_style_torch import _densify, flange_positions, measure_style_torch as robot_torch

    paths = np.asarray(build_robot_dataset("P01").trajectories)
    fast = torch.tensor(paths, requires_grad=True)
    dense = torch.tensor(paths, requires_grad=True)
    value = robot_torch(fast, "any")
    value.sum().backward()
    pts = flange_positions(_densify(dense, SUBSTEPS))
    horizontal = torch.hypot(pts[..., 0] - geo.USER_XY[0], pts[..., 1] - geo.USER_XY[1])
    lo, hi = geo.USER_Z_RANGE
    vertical = torch.relu(torch.maximum(lo - pts[..., 2], pts[..., 2] - hi))
    reference = torch.sqrt(horizontal**2 + vertical**2).amin(dim=1) * 100.0
    reference.sum().backward()
    np.testing.assert_allclose(value[:, 0].detach().numpy(), reference.detach().numpy(), atol=1e-9)
    np.testing.assert_allclose(fast.grad.numpy(), dense.grad.numpy(), atol=1e-7)
