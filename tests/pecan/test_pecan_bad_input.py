"""Bad input to training, encoding, decoding and checkpoints gives clear errors, never a silent model."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from pecan import CheckpointError, PecanConfig, PecanModel, train_pecan
from pecan.ablations import train_ours_l, train_ours_x
from pecan.checkpoint import FORMAT_VERSION, read_payload
from pecan.synthetic import make_toy_dataset, select_toy_training_set

QUICK = PecanConfig(n_tasks=2, style_dim=2, max_steps=5, n_restarts=1)


@pytest.fixture(scope="module")
def data():
    ds = make_toy_dataset(n_per_axis=3, length=12)
    idx, labels = select_toy_training_set(ds, seed=0, n_random_per_task=2)
    return ds.states[idx], labels


@pytest.fixture(scope="module")
def model(data):
    return train_pecan(*data, QUICK, seed=0)


def test_nan_or_inf_in_trajectories_is_named(data) -> None:
    trajs, labels = data
    bad = trajs.copy()
    bad[3, 4, 1] = np.nan
    with pytest.raises(ValueError, match="NaN or inf.*trajectory 3, step 4, dim 1"):
        train_pecan(bad, labels, QUICK)
    bad[3, 4, 1] = np.inf
    with pytest.raises(ValueError, match="NaN or inf"):
        train_pecan(bad, labels, QUICK)


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda y: np.where(y == 3, 7, y), "out of range"),
        (lambda y: np.where(y == 0, -2, y), "-1 \\(unlabeled\\) or >= 0"),
        (lambda y: np.where(y >= 0, 1, y), "at least 2 classes"),
        (lambda y: np.full_like(y, -1), "at least 2 classes"),
        (lambda y: y[:-1], "shape"),
        (lambda y: y + 0.5, "integers"),
        (lambda y: y.astype(str), "integers"),
    ],
)
def test_bad_labels(data, mutate, message: str) -> None:
    trajs, labels = data
    bad = mutate(labels)
    cfg = QUICK.replace(n_label_classes=4) if message == "out of range" else QUICK
    with pytest.raises(ValueError, match=message):
        train_pecan(trajs, bad, cfg)


def test_labels_required_unless_use_labels_is_false(data) -> None:
    trajs, _ = data
    with pytest.raises(ValueError, match="labels are required"):
        train_pecan(trajs, None, QUICK)
    assert train_pecan(trajs, None, QUICK.replace(use_labels=False)).n_tasks == 2


def test_label_classes_not_two_to_the_d_warn(data) -> None:
    trajs, labels = data
    with pytest.warns(UserWarning, match="2\\^d = 2"):
        train_pecan(trajs, labels, QUICK.replace(style_dim=1))
    # classes declared but never labeled are named
    with pytest.warns(UserWarning, match="\\[3\\] have no labeled"):
        train_pecan(trajs, np.where(labels == 3, -1, labels), QUICK.replace(n_label_classes=4))


def test_fewer_trajectories_than_tasks_warns(data) -> None:
    trajs, labels = data
    with pytest.warns(UserWarning, match="n_tasks=20"):
        train_pecan(trajs[:4], labels[:4], QUICK.replace(n_tasks=20))


def test_bad_shapes_and_seed(data) -> None:
    trajs, labels = data
    with pytest.raises(ValueError, match="shape \\(N, T, D\\)"):
        train_pecan(trajs[..., 0][..., None, None], labels, QUICK)
    with pytest.raises(ValueError, match="seed"):
        train_pecan(trajs, labels, QUICK, seed=-1)
    with pytest.raises(ValueError, match="PecanConfig"):
        train_pecan(trajs, labels, {"n_tasks": 2})


def test_encode_and_decode_reject_bad_input(model, data) -> None:
    trajs, _ = data
    with pytest.raises(ValueError, match="state dimensions"):
        model.encode_styles(np.zeros((2, 12, 5)))
    with pytest.raises(ValueError, match="z must have shape"):
        model.decode(np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        model.decode(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="task must be in"):
        model.decode(np.zeros(2), task=2)
    with pytest.raises(ValueError, match="task must be an int"):
        model.decode(np.zeros(2), task=0.5)


def test_ablations_names_and_labels(data) -> None:
    trajs, labels = data
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # ours-l ignores any labels, even invalid ones
        ours_l = train_ours_l(trajs, np.full(len(trajs), 99), QUICK, seed=0)
    assert ours_l.method == "ours-l" and ours_l.config.use_labels is False
    assert train_ours_x(trajs, labels, QUICK, seed=0).method == "ours-x"


def test_checkpoint_errors_name_the_file_and_the_mismatch(tmp_path, model) -> None:
    path = tmp_path / "model.pt"
    model.save(path)
    assert read_payload(path)["format_version"] == FORMAT_VERSION

    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(path.read_bytes()[:200])
    with pytest.raises(CheckpointError, match="corrupt.pt: not a readable checkpoint"):
        PecanModel.load(corrupt)

    payload = torch.load(path, weights_only=True)
    other = tmp_path / "other.pt"
    torch.save({**payload, "format_version": 99}, other)
    with pytest.raises(CheckpointError, match=f"other.pt: checkpoint format version 99; this code reads versions 1, 2, 3"):
        PecanModel.load(other)

    foreign = tmp_path / "foreign.pt"
    torch.save({"format": "segma-model"}, foreign)
    with pytest.raises(CheckpointError, match="foreign.pt: not a PECAN checkpoint"):
        PecanModel.load(foreign)

    shapes = tmp_path / "shapes.pt"
    cfg = dict(payload["config"], style_dim=3)
    torch.save({**payload, "config": cfg}, shapes)
    with pytest.raises(CheckpointError, match="shapes.pt: weights do not match.*stored \\(2, 16\\), config implies \\(3, 16\\)"):
        PecanModel.load(shapes)

    with pytest.raises(FileNotFoundError, match="missing.pt"):
        PecanModel.load(tmp_path / "missing.pt")
