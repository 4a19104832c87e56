"""End-to-end PECAN training on the tiny synthetic two-task data set, checkpoints, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from pecan import PecanConfig, PecanModel, train_pecan
from pecan.interface import StyleModel
from pecan.metrics import monotonicity, task_accuracy
from pecan.synthetic import make_toy_dataset, select_toy_training_set

FAST = dict(n_tasks=2, style_dim=2, max_steps=800, n_restarts=1)


@pytest.fixture(scope="module")
def toy():
    return make_toy_dataset(n_per_axis=5, length=40)


@pytest.fixture(scope="module")
def trained(toy):
    idx, labels = select_toy_training_set(toy, seed=0)
    return train_pecan(toy.states[idx], labels, PecanConfig(**FAST), seed=0)


def test_end_to_end_separates_tasks_and_orders_styles(toy, trained) -> None:
    assert isinstance(trained, StyleModel)
    assert task_accuracy(trained.encode_tasks(toy.states), toy.task_ids) == 1.0
    # measured on the toy set over seeds: 0.76-0.80 with this schedule
    assert monotonicity(trained.encode_styles(toy.states), toy.styles) > 0.6


def test_shapes_and_units_of_encode_and_decode(toy, trained) -> None:
    z = trained.encode_styles(toy.states)
    assert z.shape == (len(toy.states), 2) and np.all(np.abs(z) <= 1)
    out = trained.decode(np.zeros(2))
    assert out.shape == (2, 40, 2)
    assert trained.decode(np.zeros(2), task=1).shape == (40, 2)
    assert trained.decode(np.zeros((3, 2))).shape == (3, 2, 40, 2)
    # reconstructions come back in input units, close to the input
    recon = trained.reconstruct(toy.states)
    assert recon.shape == toy.states.shape
    assert np.mean((recon - toy.states) ** 2) < 0.1 * np.var(toy.states)


def test_save_load_round_trip(tmp_path, toy, trained) -> None:
    path = tmp_path / "m.pt"
    trained.save(path)
    loaded = PecanModel.load(path)
    np.testing.assert_array_equal(loaded.encode_styles(toy.states), trained.encode_styles(toy.states))
    np.testing.assert_array_equal(loaded.decode(np.array([0.3, -0.2])), trained.decode(np.array([0.3, -0.2])))
    assert loaded.config == trained.config and loaded.method == "pecan"


def test_same_seed_same_weights_other_seed_differs(toy) -> None:
    idx, labels = select_toy_training_set(toy, seed=1)
    cfg = PecanConfig(**{**FAST, "max_steps": 60})
    a = train_pecan(toy.states[idx], labels, cfg, seed=3)
    b = train_pecan(toy.states[idx], labels, cfg, seed=3)
    c = train_pecan(toy.states[idx], labels, cfg, seed=4)
    for k, v in a.net.state_dict().items():
        assert np.array_equal(v.numpy(), b.net.state_dict()[k].numpy()), k
    assert any(not np.array_equal(v.numpy(), c.net.state_dict()[k].numpy()) for k, v in a.net.state_dict().items())
