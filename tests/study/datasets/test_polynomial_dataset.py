"""Polynomial styles (appendix D): the data set, its coefficient measure and the training sets."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from study.benchmark.env_polynomial import PolynomialProvider
from study.datasets import polynomial as poly


@pytest.mark.parametrize("dim", [4, 5, 6])
def test_the_set_has_3_to_the_d_styles_in_both_tasks_and_is_deterministic(dim) -> None:
    ds = poly.build_polynomial_dataset(dim - 1)
    assert ds.states.shape == (2 * 3**dim, 30, 2)
    assert np.bincount(ds.task_ids).tolist() == [3**dim, 3**dim]
    np.testing.assert_array_equal(ds.coefficients[: 3**dim], ds.coefficients[3**dim:])
    np.testing.assert_array_equal(poly.build_polynomial_dataset(dim - 1).states, ds.states)
    assert len({tuple(c) for c in ds.coefficients[: 3**dim]}) == 3**dim


def test_a_trajectory_follows_its_formula() -> None:
    traj = poly.polynomial_trajectory([1.0, 0.5, 1.5, 1.0], task=1, length=5)
    x = np.linspace(-1, 1, 5)
    np.testing.assert_allclose(traj[:, 0], x)
    np.testing.assert_allclose(traj[:, 1], -(1.0 + 0.5 * x + 1.5 * x**2 + 1.0 * x**3))


def test_least_squares_recovers_the_commanded_coefficients() -> None:
    ds = poly.build_polynomial_dataset(5)
    np.testing.assert_allclose(ds.measured, ds.coefficients, atol=1e-9)
    rng = np.random.default_rng(0)
    a = rng.uniform(0.5, 1.5, 6)
    noisy = poly.polynomial_trajectory(a, 0) + np.c_[np.zeros(30), rng.normal(0, 0.01, 30)]
    provider = PolynomialProvider(dim=6, name="polynomial-6")
    tol = np.asarray(provider.style_space.tolerance)
    assert np.all(np.abs(poly.measure_coefficients(noisy, 0, 5) - a) < tol)


def test_no_trajectory_of_one_task_equals_one_of_the_other() -> None:
    ds = poly.build_polynomial_dataset(3)
    y0, y1 = ds.states[ds.task_ids == 0, :, 1], ds.states[ds.task_ids == 1, :, 1]
    gap = np.abs(y0[:, None, :] - y1[None, :, :]).max(axis=2)
    assert gap.min() > 0.5  # positive coefficients: b is always identifiable


def test_bad_input_is_refused_or_unmeasurable() -> None:
    with pytest.raises(ValueError, match="degree"):
        poly.build_polynomial_dataset(-1)
    with pytest.raises(ValueError, match="low < high"):
        poly.build_polynomial_dataset(3, coef_range=(1.0, 1.0))
    flat_x = np.c_[np.zeros(30), np.linspace(0, 1, 30)]
    with pytest.raises(ValueError, match="cannot determine"):
        poly.measure_coefficients(flat_x, 0, 3)
    provider = PolynomialProvider()
    data = provider.load()
    out = provider.measure(data, np.stack([flat_x, data.trajectories[0], np.full((30, 2), np.nan)]), 0)
    assert np.isnan(out[0]).all() and np.isnan(out[2]).all()
    np.testing.assert_allclose(out[1], data.measured[0])
    with pytest.raises(ValueError, match="no data-set file"):
        PolynomialProvider(path="x.npz").load()


@pytest.mark.parametrize("dim", [4, 5, 6])
def test_the_training_set_is_half_of_the_set_with_the_labelled_corners(dim) -> None:
    provider = PolynomialProvider(dim=dim, name=f"polynomial-{dim}")
    data = provider.load()
    assert provider.n_extremes_per_task == 2**dim
    sel = provider.select(data, 3, provider.default_n_random_per_task, "extremes")
    assert len(sel.indices) == 3**dim + 1  # |Ξ| / 2 rounded up: (3^d + 1) / 2 per task
    assert len(set(sel.indices.tolist())) == len(sel.indices)
    assert np.sum(sel.labels >= 0) == 2 * 2**dim
    mid = 1.0
    for i, lab in zip(sel.indices[sel.labels >= 0], sel.labels[sel.labels >= 0]):
        np.testing.assert_array_equal(np.sign(data.commanded[i] - mid), data.label_corners[lab])
    np.testing.assert_array_equal(data.label_corners, list(itertools.product([-1, 1], repeat=dim)))
    again = provider.select(data, 3, provider.default_n_random_per_task, "extremes")
    np.testing.assert_array_equal(again.indices, sel.indices)
    other = provider.select(data, 4, provider.default_n_random_per_task, "extremes")
    assert not np.array_equal(other.indices, sel.indices)
    x = provider.select(data, 3, 5, "intermediate")
    corner_ids = set(poly.corner_style_ids(dim - 1).tolist())
    assert not corner_ids & {int(i) % 3**dim for i in x.indices[x.labels >= 0]}


def test_provider_measure_equals_the_data_sets_measured_styles() -> None:
    provider = PolynomialProvider(dim=5, name="polynomial-5")
    data = provider.load()
    for task in (0, 1):
        own = data.task_ids == task
        np.testing.assert_allclose(provider.measure(data, data.trajectories[own], task), data.measured[own])
