"""The planar-reach family (`study.benchmark.env_reach`): shapes, determinism, labels against the
measured styles, the differentiable measure and refusals."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from study.benchmark.env_reach import (
    STYLE_RANGES, VARIANTS, ReachProvider, measure_reach, reach_trajectory, timing_exponent,
)
from study.benchmark.envs import get_env


@pytest.mark.parametrize("name, shape, n_tasks, dim", [("reach-3", (108, 45, 2), 3, 2),
                                                        ("reach-2", (128, 80, 3), 2, 3)])
def test_shapes_and_style_space(name, shape, n_tasks, dim) -> None:
    provider = get_env(name)
    data = provider.load()
    assert data.trajectories.shape == shape
    assert (data.n_tasks, data.style_dim) == (n_tasks, dim)
    assert data.measured.shape == data.commanded.shape == (shape[0], dim)
    assert np.bincount(data.task_ids).tolist() == [shape[0] // n_tasks] * n_tasks
    assert data.label_corners.shape == (2 ** dim, dim)
    space = provider.style_space
    assert space.names == VARIANTS[name].styles and space.dim == dim
    for lo, hi, tol in zip(space.low, space.high, space.tolerance):
        assert tol == pytest.approx((hi - lo) / 6.0)


def test_the_data_set_is_a_function_of_its_seed() -> None:
    a, b = ReachProvider("reach-2", data_seed=3).load(), ReachProvider("reach-2", data_seed=3).load()
    other = ReachProvider("reach-2", data_seed=4).load()
    assert np.array_equal(a.trajectories, b.trajectories)
    assert not np.array_equal(a.trajectories, other.trajectories)
    assert np.array_equal(a.commanded, other.commanded)  # the seed draws the noise, not the styles
    sel_a = get_env("reach-3").select(get_env("reach-3").load(), 7, 2, "extremes")
    sel_b = get_env("reach-3").select(get_env("reach-3").load(), 7, 2, "extremes")
    assert np.array_equal(sel_a.indices, sel_b.indices) and np.array_equal(sel_a.labels, sel_b.labels)


@pytest.mark.parametrize("name", ["reach-3", "reach-2"])
def test_the_measure_returns_the_generated_style(name) -> None:
    exact = ReachProvider(name, noise_m=0.0).load()
    assert np.abs(exact.measured - exact.commanded).max() < 1e-8
    noisy = get_env(name).load()  # 3 mm noise moves the measure far less than the tolerance
    tol = np.asarray(get_env(name).style_space.tolerance)
    assert np.all(np.abs(noisy.measured - noisy.commanded).max(axis=0) < 0.1 * tol)


def test_hand_computed_reach() -> None:
    task = VARIANTS["reach-3"].tasks[0]  # (0, 0) -> (1, 0), centre bump
    traj = reach_trajectory(task, {"detour": 0.2, "timing": 0.5}, 45)
    assert timing_exponent(0.5, 45) == pytest.approx(1.0)  # constant speed
    np.testing.assert_allclose(traj[:, 0], np.linspace(0, 1, 45), atol=1e-12)
    np.testing.assert_allclose(traj[22, 1], 0.2, atol=1e-12)  # mid-path: the full detour to the left
    assert np.allclose(traj[[0, -1]], [[0, 0], [1, 0]])
    fast = reach_trajectory(task, {"detour": 0.0, "timing": 0.65}, 45)
    assert fast[22, 0] > 0.5  # a fast start is past half way at half time


@pytest.mark.parametrize("name", ["reach-3", "reach-2"])
@pytest.mark.parametrize("mode", ["extremes", "intermediate"])
def test_labels_are_the_corners_of_the_measured_styles(name, mode) -> None:
    provider = get_env(name)
    data = provider.load()
    sel = provider.select(data, 100, provider.default_n_random_per_task, mode)
    per_task = provider.n_extremes_per_task + provider.default_n_random_per_task
    assert len(sel.indices) == data.n_tasks * per_task == len(set(sel.indices.tolist()))
    assert np.bincount(data.task_ids[sel.indices]).tolist() == [per_task] * data.n_tasks
    labelled = sel.labels >= 0
    assert labelled.sum() == data.n_tasks * provider.n_extremes_per_task
    centre = (np.asarray(provider.style_space.low) + np.asarray(provider.style_space.high)) / 2
    signs = np.sign(data.measured[sel.indices[labelled]] - centre)
    if mode == "extremes":  # label i is corner i: the measured style sits at that corner's ends
        assert np.array_equal(signs, data.label_corners[sel.labels[labelled]])
        low, high = data.measured.min(axis=0), data.measured.max(axis=0)
        m = data.measured[sel.indices[labelled]]
        assert np.all(np.minimum(np.abs(m - low), np.abs(m - high)) < 0.03 * (high - low))  # within the noise
    else:  # Ours-X: interior styles, the same in every task, no grid corner labelled
        s = data.commanded[sel.indices[labelled]]
        assert np.all((s > np.asarray(provider.style_space.low)) & (s < np.asarray(provider.style_space.high)))
        by_task = s.reshape(data.n_tasks, -1, data.style_dim)
        assert all(np.array_equal(by_task[0], t) for t in by_task)


def test_the_torch_measure_is_differentiable_and_matches_numpy() -> None:
    provider = get_env("reach-2")
    data = provider.load()
    sel = provider.select(data, 0, 4, "extremes")
    measure = provider.style_measure(data, sel)
    assert len(measure.context) == len(sel.indices) and list(measure.scale) == list(provider.style_space.tolerance)
    x = torch.tensor(data.trajectories[data.task_ids == 1][:5], dtype=torch.float64, requires_grad=True)
    got = measure.fn(x, 1)
    got.sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all() and x.grad[..., :2].abs().sum() > 0
    np.testing.assert_allclose(got.detach().numpy(), data.measured[data.task_ids == 1][:5], atol=1e-10)
    np.testing.assert_allclose(provider.measure(data, x.detach().numpy(), 1), got.detach().numpy(), atol=1e-12)


def test_bad_arguments_are_refused_with_a_message() -> None:
    with pytest.raises(ValueError, match="unknown reach variant 'reach-4'; valid: reach-3, reach-2"):
        ReachProvider("reach-4")
    with pytest.raises(ValueError, match="noise_m must lie in"):
        ReachProvider("reach-3", noise_m=-1.0)
    with pytest.raises(ValueError, match="data_seed must be a non-negative integer"):
        ReachProvider("reach-3", data_seed=-2)
    provider = get_env("reach-3")
    data = provider.load()
    with pytest.raises(ValueError, match="unknown label_mode 'corners'"):
        provider.select(data, 0, 2, "corners")
    with pytest.raises(ValueError, match="n_random_per_task must be a non-negative integer"):
        provider.select(data, 0, -1, "extremes")
    with pytest.raises(ValueError, match="n_random_per_task=40 exceeds the 32 unlabeled styles per task"):
        provider.select(data, 0, 40, "extremes")
    with pytest.raises(ValueError, match="timing must lie in"):
        timing_exponent(0.9, 45)
    with pytest.raises(ValueError, match="reach-3 has no data-set file"):
        ReachProvider("reach-3", path="x.npz").load()


def test_corner_grid_covers_the_declared_ranges() -> None:
    data = get_env("reach-2").load()
    for j, name in enumerate(VARIANTS["reach-2"].styles):
        assert (data.commanded[:, j].min(), data.commanded[:, j].max()) == STYLE_RANGES[name]
    assert {tuple(r) for r in np.sign(data.commanded[:, :1])} <= {(-1.0,), (1.0,)}  # detour levels avoid 0
    assert len({tuple(r) for r in data.commanded}) == 4 ** 3
    assert len(list(itertools.product([-1, 1], repeat=3))) == get_env("reach-2").n_extremes_per_task
