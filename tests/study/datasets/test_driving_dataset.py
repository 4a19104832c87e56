"""The 352-trajectory driving data set, its file format and the training-set selection."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from study.datasets import driving as dd
from study.envs.driving import N_STEPS, TASKS, bumper_distance_m

FT = 0.3048


@pytest.fixture(scope="module")
def dataset() -> dd.DrivingDataset:
    calls: list[tuple[int, int]] = []
    ds = dd.build_driving_dataset(seed=0, progress=lambda done, total: calls.append((done, total)))
    assert calls[0] == (1, 352) and calls[-1] == (352, 352) and len(calls) == 352
    return ds


def test_shape_and_layout(dataset: dd.DrivingDataset) -> None:
    assert len(dataset) == 352
    assert dataset.states.shape == (352, N_STEPS, 4)
    assert dataset.tasks == TASKS
    assert dataset.dt == 0.2
    assert np.array_equal(np.bincount(dataset.task_ids), [176, 176])
    grid = dd.grid_styles()
    assert grid.shape == (176, 2)
    assert np.array_equal(dataset.commanded[:176], grid) and np.array_equal(dataset.commanded[176:], grid)
    assert dataset.index_of("intersection", 44.0, 12.0) == 176 + 1 * 11 + 1
    with pytest.raises(ValueError, match="no highway trajectory with style"):
        dataset.index_of("highway", 41.0, 12.0)


def test_every_style_is_realised_and_no_trajectory_collides(dataset: dd.DrivingDataset) -> None:
    err = np.abs(dataset.measured - dataset.commanded)
    assert err[:, 0].max() <= 2.0 and err[:, 1].max() <= 1.0
    for states, task_id, (_, gap_ft) in zip(dataset.states, dataset.task_ids, dataset.commanded):
        distance = bumper_distance_m(states, TASKS[task_id])
        assert distance.min() > 0.0  # the rectangles never touch
        assert distance.min() >= gap_ft * FT - 1e-3


def test_build_is_deterministic(dataset: dd.DrivingDataset) -> None:
    """Same seed -> bit-identical trajectories (the scripted scenarios make the seed irrelevant)."""
    from study.envs.driving import generate_trajectory

    for i in (0, 97, 175, 176, 300, 351):
        task = TASKS[dataset.task_ids[i]]
        again = generate_trajectory(task, *dataset.commanded[i], seed=0).states
        assert again.tobytes() == dataset.states[i].tobytes()


@pytest.mark.slow
def test_two_full_builds_are_bit_identical(dataset: dd.DrivingDataset) -> None:
    other = dd.build_driving_dataset(seed=0)
    for field in ("states", "commanded", "measured", "task_ids"):
        assert getattr(other, field).tobytes() == getattr(dataset, field).tobytes()


def test_save_load_round_trip(dataset: dd.DrivingDataset, tmp_path: Path) -> None:
    path = dd.save_driving_dataset(dataset, tmp_path / "sub" / "d.npz")
    assert path.is_file() and sorted(p.name for p in path.parent.iterdir()) == ["d.npz"]  # no temporary left
    back = dd.load_driving_dataset(path)
    for field in ("states", "commanded", "measured", "task_ids"):
        assert np.array_equal(getattr(back, field), getattr(dataset, field))
    assert (back.tasks, back.dt, back.seed) == (dataset.tasks, dataset.dt, dataset.seed)
    with np.load(path) as npz:
        assert int(npz["format_version"]) == dd.FORMAT_VERSION
        assert "states=m" in npz["units"].tolist()


def _write(path: Path, **arrays) -> Path:
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


def _arrays(ds: dd.DrivingDataset) -> dict:
    return dict(
        states=ds.states[:4], commanded=ds.commanded[:4], measured=ds.measured[:4],
        task_ids=ds.task_ids[:4], tasks=np.array(ds.tasks), dt=np.float64(ds.dt), units=dd.UNITS,
        format_version=np.int64(dd.FORMAT_VERSION), generator_version=np.str_(dd.GENERATOR_VERSION), seed=np.int64(0),
    )


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"format_version": np.int64(99)}, "format_version 99 is not supported"),
        ({"states": np.zeros((4, 10, 3))}, r"states must have shape \(N, T, 4\)"),
        ({"commanded": np.zeros((3, 2))}, r"commanded must have shape \(4, 2\)"),
        ({"measured": np.full((4, 2), np.nan)}, "measured must hold finite floats"),
        ({"task_ids": np.array([0, 1, 2, 0])}, "task_ids must be"),
        ({"dt": np.float64(-1.0)}, "dt must be a positive number"),
        ({"units": np.array(["states=ft"])}, "units must be"),
    ],
)
def test_load_names_file_and_problem(dataset: dd.DrivingDataset, tmp_path: Path, change, match) -> None:
    path = _write(tmp_path / "bad.npz", **{**_arrays(dataset), **change})
    with pytest.raises(ValueError, match=match) as info:
        dd.load_driving_dataset(path)
    assert str(path) in str(info.value)


def test_load_rejects_missing_keys_and_garbage(dataset: dd.DrivingDataset, tmp_path: Path) -> None:
    arrays = _arrays(dataset)
    del arrays["states"]
    with pytest.raises(ValueError, match=r"missing \['states'\]"):
        dd.load_driving_dataset(_write(tmp_path / "partial.npz", **arrays))
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip file at all")
    with pytest.raises(ValueError, match="garbage.npz: not a readable .npz"):
        dd.load_driving_dataset(garbage)
    with pytest.raises(FileNotFoundError, match="nowhere.npz: no such"):
        dd.load_driving_dataset(tmp_path / "nowhere.npz")


def test_load_or_build_uses_the_cache(dataset, tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "cache.npz"
    built: list[int] = []

    def fake_build(seed: int = 0, progress=None):
        built.append(seed)
        return dataclasses.replace(dataset, seed=seed)

    monkeypatch.setattr(dd, "build_driving_dataset", fake_build)
    first = dd.load_or_build_driving_dataset(path, seed=0)
    assert built == [0] and path.is_file()
    again = dd.load_or_build_driving_dataset(path, seed=0)
    assert built == [0] and np.array_equal(again.states, first.states)
    dd.load_or_build_driving_dataset(path, seed=5)  # other seed: rebuilt
    assert built == [0, 5]
    path.write_bytes(b"corrupt")  # unreadable: rebuilt
    dd.load_or_build_driving_dataset(path, seed=5)
    assert built == [0, 5, 5]
    dd.save_driving_dataset(dataclasses.replace(dataset, seed=5, generator_version="0"), path)
    dd.load_or_build_driving_dataset(path, seed=5)  # made by an older scenario version: rebuilt
    assert built == [0, 5, 5, 5] and dd.load_driving_dataset(path).generator_version == dd.GENERATOR_VERSION
    monkeypatch.chdir(tmp_path)
    dd.load_or_build_driving_dataset(seed=1)
    assert (tmp_path / "data" / "driving_dataset.npz").is_file()


def test_select_extremes(dataset: dd.DrivingDataset) -> None:
    sel = dd.select_training_set(dataset, seed=3)
    assert sel.indices.shape == (16,) and sel.labels.shape == (16,)
    assert sel.label_mode == "extremes"
    assert np.array_equal(sel.label_styles, dd.CORNERS)
    for t in range(2):
        part = slice(8 * t, 8 * t + 8)
        idx, lab = sel.indices[part], sel.labels[part]
        assert np.all(dataset.task_ids[idx] == t)
        assert np.array_equal(lab, [0, 1, 2, 3, -1, -1, -1, -1])
        assert np.array_equal(dataset.commanded[idx[:4]], dd.CORNERS)
        corners = {tuple(c) for c in dd.CORNERS}
        assert not {tuple(s) for s in dataset.commanded[idx[4:]]} & corners
    assert len(set(sel.indices.tolist())) == 16
    study = dd.select_training_set(dataset, seed=3, n_random_per_task=8)
    assert study.indices.shape == (24,) and (study.labels == -1).sum() == 16


def test_selection_is_deterministic_in_the_seed(dataset: dd.DrivingDataset) -> None:
    for mode in dd.LABEL_MODES:
        a = dd.select_training_set(dataset, seed=11, label_mode=mode)
        b = dd.select_training_set(dataset, seed=11, label_mode=mode)
        assert np.array_equal(a.indices, b.indices) and np.array_equal(a.labels, b.labels)
        others = [dd.select_training_set(dataset, seed=s, label_mode=mode).indices for s in range(5)]
        assert len({o.tobytes() for o in others}) > 1


def test_select_intermediate_labels(dataset: dd.DrivingDataset) -> None:
    sel = dd.select_training_set(dataset, seed=2, n_random_per_task=4, label_mode="intermediate")
    assert sel.indices.shape == (16,)
    styles = sel.label_styles
    assert styles.shape == (4, 2) and len({tuple(s) for s in styles}) == 4
    assert np.all((styles[:, 0] > 40) & (styles[:, 0] < 100) & (styles[:, 1] > 10) & (styles[:, 1] < 30))
    for label in range(4):  # one class = the same style in both tasks
        members = sel.indices[sel.labels == label]
        assert sorted(dataset.task_ids[members]) == [0, 1]
        assert np.all(dataset.commanded[members] == styles[label])
    assert len(set(sel.indices.tolist())) == 16


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"label_mode": "corners"}, "unknown label_mode 'corners'"),
        ({"n_random_per_task": -1}, "non-negative integer"),
        ({"n_random_per_task": 2.5}, "non-negative integer"),
        ({"n_random_per_task": 173}, "exceeds the 172 unlabeled highway"),
    ],
)
def test_select_rejects_bad_arguments(dataset, kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        dd.select_training_set(dataset, seed=0, **kwargs)
