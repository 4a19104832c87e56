"""Driving pools for the preference baseline, against a small fake of `DrivingDataset`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from aprel_baseline import SamplingBelief
from study.preference import driving_pool, learned_behaviour


@dataclass
class FakeDataset:
    measured: np.ndarray
    task_ids: np.ndarray
    tasks: tuple[str, ...] = ("highway", "intersection")


def _grid_dataset() -> FakeDataset:
    """16 speeds × 11 gaps per task, interleaved tasks, slightly different measurements per task."""
    speeds, gaps = np.meshgrid(np.linspace(40, 100, 16), np.linspace(10, 30, 11), indexing="ij")
    styles = np.column_stack([speeds.ravel(), gaps.ravel()])
    measured = np.empty((352, 2))
    measured[0::2] = styles + [0.5, 0.2]
    measured[1::2] = styles - [0.3, 0.1]
    return FakeDataset(measured, np.tile([0, 1], 176))


def test_pool_per_task_with_features_normalised_over_it() -> None:
    ds = _grid_dataset()
    pool = driving_pool(ds, "intersection")
    assert pool.task == "intersection"
    assert pool.features.shape == (176, 2) and pool.styles.shape == (176, 2)
    np.testing.assert_array_equal(pool.indices, np.arange(1, 352, 2))
    np.testing.assert_array_equal(pool.styles, ds.measured[pool.indices])
    np.testing.assert_allclose(pool.features.min(axis=0), 0.0)
    np.testing.assert_allclose(pool.features.max(axis=0), 1.0)
    np.testing.assert_allclose(pool.features[0], [0.0, 0.0])
    np.testing.assert_allclose(pool.to_features([[70 - 0.3, 20 - 0.1]]), [[0.5, 0.5]])


def test_zero_variance_feature_does_not_divide_by_zero() -> None:
    ds = FakeDataset(np.column_stack([np.linspace(40, 100, 5), np.full(5, 20.0)]), np.zeros(5, int))
    pool = driving_pool(ds, "highway")
    assert np.all(np.isfinite(pool.features))
    np.testing.assert_array_equal(pool.features[:, 1], 0.0)
    np.testing.assert_allclose(pool.features[:, 0], np.linspace(0, 1, 5))


def test_learned_behaviour_is_the_best_pool_trajectory_per_task() -> None:
    ds = _grid_dataset()
    pools = {task: driving_pool(ds, task) for task in ds.tasks}
    belief = SamplingBelief(2, rng=0)
    belief._samples = np.tile([0.8, -0.6], (belief.n_samples, 1))  # fast and close: (100 km/h, 10 ft)
    shown = learned_behaviour(belief, pools)
    assert set(shown) == {"highway", "intersection"}
    assert ds.task_ids[shown["highway"]] == 0 and ds.task_ids[shown["intersection"]] == 1
    np.testing.assert_allclose(ds.measured[shown["highway"]], [100.5, 10.2])
    np.testing.assert_allclose(ds.measured[shown["intersection"]], [99.7, 9.9])


def test_bad_input() -> None:
    ds = _grid_dataset()
    with pytest.raises(ValueError, match="unknown task 'parking'"):
        driving_pool(ds, "parking")
    with pytest.raises(ValueError, match="no trajectories of task 'intersection'"):
        driving_pool(FakeDataset(ds.measured[:4], np.zeros(4, int)), "intersection")
    with pytest.raises(ValueError, match=r"measured must be \(N, 2\)"):
        driving_pool(FakeDataset(ds.measured[:, :1], ds.task_ids), "highway")
    bad = ds.measured.copy()
    bad[0, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        driving_pool(FakeDataset(bad, ds.task_ids), "highway")
    with pytest.raises(ValueError, match="styles must be finite"):
        driving_pool(ds, "highway").to_features([1.0, 2.0, 3.0])


@pytest.mark.slow
def test_pools_of_the_real_driving_data_set(tmp_path) -> None:
    from study.datasets.driving import load_or_build_driving_dataset

    ds = load_or_build_driving_dataset(tmp_path / "driving.npz", seed=0)  # ~35 s to build
    pools = {task: driving_pool(ds, task) for task in ds.tasks}
    belief = SamplingBelief(2, rng=0)
    belief._samples = np.tile([0.8, -0.6], (belief.n_samples, 1))  # fast and close
    shown = learned_behaviour(belief, pools)
    for task, pool in pools.items():
        assert pool.features.shape == (176, 2) and len(np.unique(pool.features, axis=0)) == 176
        np.testing.assert_array_equal(pool.indices, ds.task_indices(task))
        assert pool.features.min() >= 0.0 and pool.features.max() <= 1.0
        np.testing.assert_allclose(ds.commanded[shown[task]], [100.0, 10.0])


def test_quadratic_features_let_the_learned_behaviour_be_an_interior_style() -> None:
    """With the quadratic map a reward can peak inside the grid; with the linear map it cannot."""
    import numpy as np

    from aprel_baseline import best_trajectory
    from study.preference import driving_pool

    speeds, gaps = np.meshgrid(np.linspace(40, 100, 16), np.linspace(10, 30, 11), indexing="ij")
    styles = np.column_stack([speeds.ravel(), gaps.ravel()])

    class _Data:
        measured = styles
        task_ids = np.zeros(len(styles), dtype=int)
        tasks = ("highway",)

    quad = driving_pool(_Data(), "highway", features="quadratic")
    assert quad.features.shape == (176, 4)

    class _Belief:
        dim = 4
        mean = np.array([0.0, 0.0, 1.0, 1.0]) / np.sqrt(2.0)

    best = styles[best_trajectory(_Belief(), quad.features)]
    # the middle of the grid: 70 km/h (grid step 4 km/h) and 20 ft
    assert abs(best[0] - 70.0) <= 2.0 and best[1] == 20.0
    np.testing.assert_allclose(quad.to_features(styles), quad.features)
    with pytest.raises(ValueError, match="cubic.*linear"):
        driving_pool(_Data(), "highway", features="cubic")
