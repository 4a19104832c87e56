"""The five SPEC §3 metrics against hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest

from pecan.metrics import disentanglement, inconsistency, monotonicity, task_accuracy, trajectory_error


def test_task_accuracy_perfect_partition_under_any_relabeling() -> None:
    assert task_accuracy([1, 1, 0, 0], [0, 0, 1, 1]) == 1.0
    assert task_accuracy([5, 5, 2, 2], ["a", "a", "b", "b"]) == 1.0


def test_task_accuracy_everything_in_one_task_is_one_over_n_tasks() -> None:
    assert task_accuracy([0] * 6, [0, 0, 1, 1, 2, 2]) == pytest.approx(1 / 3)


def test_task_accuracy_best_matching_by_hand() -> None:
    # latent 0 holds true {0,0,1}, latent 1 holds true {1}; best: 0->0, 1->1 => 3/4 correct
    assert task_accuracy([0, 0, 0, 1], [0, 0, 1, 1]) == pytest.approx(0.75)
    # more latent ids than tasks: the unmatched id counts as wrong (4 of 6 matched)
    assert task_accuracy([0, 0, 1, 1, 2, 2], [0, 0, 1, 1, 1, 1]) == pytest.approx(4 / 6)


def test_task_accuracy_length_mismatch_is_an_error() -> None:
    with pytest.raises(ValueError, match="entries"):
        task_accuracy([0, 1], [0, 1, 1])


def test_trajectory_error_is_mean_squared_error() -> None:
    a = np.zeros((2, 3, 1))
    b = np.zeros((2, 3, 1))
    b[0, 0, 0] = 3.0  # one squared error of 9 over 6 entries
    assert trajectory_error(a, b) == pytest.approx(1.5)
    with pytest.raises(ValueError, match="same"):
        trajectory_error(a, b[:, :2])
    with pytest.raises(ValueError, match="NaN"):
        trajectory_error(a, np.full_like(a, np.nan))


def test_inconsistency_by_hand() -> None:
    z = np.array([[0.0, 0.0], [3.0, 4.0], [1.0, 0.0], [1.0, 1.0]])
    styles = np.array([[0.0], [0.0], [1.0], [1.0]])
    tasks = np.array([0, 1, 0, 1])
    # pairs: (0,1) distance 5, (2,3) distance 1 => mean 3
    assert inconsistency(z, styles, tasks) == pytest.approx(3.0)


def test_inconsistency_ignores_same_task_pairs_and_uses_tolerance() -> None:
    z = np.array([[0.0], [10.0], [2.0]])
    styles = np.array([[0.0], [0.0], [0.05]])
    tasks = np.array([0, 0, 1])
    # exact: no cross-task pair with equal style
    with pytest.raises(ValueError, match="no pair"):
        inconsistency(z, styles, tasks)
    # with atol 0.1 the pairs (0,2) and (1,2) count: (2 + 8) / 2
    assert inconsistency(z, styles, tasks, atol=0.1) == pytest.approx(5.0)


def test_monotonicity_is_one_for_a_monotone_map_and_scale_free() -> None:
    theta = np.array([[0.0, 10.0], [1.0, 10.0], [2.0, 30.0], [5.0, 20.0]])
    # a latent that is the min-max normalised style: distances equal => rank correlation 1
    z = (theta - theta.min(0)) / np.ptp(theta, 0)
    assert monotonicity(z * 0.5, theta) == pytest.approx(1.0)


def test_monotonicity_by_hand() -> None:
    theta = np.array([[0.0], [1.0], [2.0]])  # normalised 0, .5, 1: distances (.5, 1, .5)
    z = np.array([[0.0], [2.0], [3.0]])  # distances (2, 3, 1)
    # ranks: true (1.5, 3, 1.5), latent (2, 3, 1) => Spearman = Pearson of ranks = 0.866...
    assert monotonicity(z, theta) == pytest.approx(np.sqrt(3) / 2)
    assert monotonicity(np.zeros((3, 1)), theta) == 0.0


def test_disentanglement_aligns_dimensions() -> None:
    theta = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    swapped = theta[:, ::-1] * np.array([-2.0, 3.0])
    assert disentanglement(swapped, theta) == pytest.approx(1.0)


def test_disentanglement_with_fewer_or_more_latent_dims() -> None:
    theta = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    assert disentanglement(theta[:, 1], theta) == pytest.approx(1.0)
    z3 = np.c_[theta, np.array([1.0, -1.0, 1.0, -1.0])]
    assert disentanglement(z3, theta) == pytest.approx(1.0)
    # a latent equal to theta_1 + theta_2 correlates 1/sqrt(2) with each style dimension
    assert disentanglement(theta.sum(1), theta) == pytest.approx(1 / np.sqrt(2))
    # a constant latent dimension correlates 0
    assert disentanglement(np.ones((4, 1)), theta) == 0.0
