"""The robot-arm benchmark env: the study's three arm tasks over 11 styles each."""

from __future__ import annotations

import numpy as np
import pytest

from study.benchmark.env_robot_arm import RobotArmProvider
from study.envs import robot


@pytest.fixture(scope="module")
def arm():
    provider = RobotArmProvider()
    return provider, provider.load()


def test_the_set_holds_every_task_at_11_styles_extremes_and_intermediates(arm) -> None:
    provider, data = arm
    assert data.trajectories.shape == (33, robot.N_STEPS, 6)
    assert np.bincount(data.task_ids).tolist() == [11, 11, 11]
    np.testing.assert_allclose(data.commanded[:11, 0], np.arange(20.0, 41.0, 2.0))
    np.testing.assert_array_equal(RobotArmProvider().load().trajectories, data.trajectories)


def test_fk_measure_recovers_the_commanded_styles_and_matches_the_data(arm) -> None:
    provider, data = arm
    assert np.all(np.abs(data.measured - data.commanded) <= robot.STYLE_TOL_CM)
    for task in range(3):
        own = data.task_ids == task
        np.testing.assert_allclose(provider.measure(data, data.trajectories[own], task), data.measured[own])


def test_a_path_outside_the_joint_limits_is_unmeasurable(arm) -> None:
    provider, data = arm
    bad = data.trajectories[:1].copy()
    bad[0, 3, 0] = 10.0  # rad, beyond joint 1's limit
    assert np.isnan(provider.measure(data, bad, 0)).all()


def test_selection_labels_the_closest_and_farthest_demo_per_task(arm) -> None:
    provider, data = arm
    sel = provider.select(data, 0, provider.default_n_random_per_task, "extremes")
    assert len(sel.indices) == 9
    for i, lab in zip(sel.indices, sel.labels):
        if lab >= 0:
            assert data.commanded[i, 0] == (20.0 if data.label_corners[lab, 0] < 0 else 40.0)
        else:
            assert 20.0 < data.commanded[i, 0] < 40.0
    x = provider.select(data, 0, 1, "intermediate")
    styles = data.commanded[x.indices[x.labels >= 0], 0].reshape(3, 2)
    assert np.all((styles > 20) & (styles < 40)) and np.all(styles[:, 0] < styles[:, 1])
    assert np.all(styles == styles[0])  # the same two styles in every task
    with pytest.raises(ValueError, match="exceeds the 9 unlabeled"):
        provider.select(data, 0, 10, "extremes")
