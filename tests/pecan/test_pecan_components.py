"""Unit tests of the PECAN components: config, codec (normalisation/resampling), networks."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pecan import PecanConfig
from pecan.codec import TrajectoryCodec
from pecan.network import (
    PecanNet, gumbel_straight_through, init_classifier, init_linear_layers, mlp, one_hot, run_mlp,
)
from pecan.preprocessing import interpolation_matrix, resample, whitening_projection


def test_config_defaults_round_trip_and_replace() -> None:
    cfg = PecanConfig(n_tasks=2, style_dim=2)
    assert cfg.ce_weight == cfg.recon_weight == 1.0 and cfg.gumbel_temperature == 1.0
    assert PecanConfig.from_dict(cfg.to_dict()) == cfg
    assert cfg.replace(use_labels=False).use_labels is False


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"n_tasks": 0}, "n_tasks must be >= 1"),
        ({"style_dim": 0}, "style_dim"),
        ({"lr": 0.0}, "lr must be > 0"),
        ({"representation": "pixels"}, "representation"),
        ({"activation": "gelu"}, "activation"),
        ({"n_label_classes": 1}, "n_label_classes"),
        ({"n_restarts": 0}, "n_restarts"),
        ({"seq_len": 1}, "seq_len"),
        ({"ce_weight": -1.0}, "ce_weight"),
        ({"n_tasks": 2.5}, "integer"),
    ],
)
def test_config_rejects_bad_values(changes: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        PecanConfig(**{"n_tasks": 2, "style_dim": 2, **changes})


def test_config_from_dict_names_unknown_fields() -> None:
    with pytest.raises(ValueError, match="bogus"):
        PecanConfig.from_dict({"n_tasks": 2, "style_dim": 1, "bogus": 3})


def test_interpolation_matrix_matches_resample() -> None:
    x = np.random.default_rng(0).normal(size=(3, 17, 2))
    w = interpolation_matrix(17, 30)
    np.testing.assert_allclose(np.einsum("lt,ntd->nld", w, x), resample(x, 30), atol=1e-12)
    np.testing.assert_allclose(interpolation_matrix(5, 5), np.eye(5), atol=1e-12)


@pytest.mark.parametrize("representation", ["states", "deltas"])
@pytest.mark.parametrize("normalization", ["step", "dim"])
def test_codec_round_trip_is_exact_at_the_internal_length(representation: str, normalization: str) -> None:
    x = np.cumsum(np.random.default_rng(1).normal(size=(5, 30, 3)), axis=1)
    codec = TrajectoryCodec.fit(x, 30, representation, normalization)
    feats = codec.features(x)
    assert feats.shape == (5, 90) and feats.dtype == np.float32
    np.testing.assert_allclose(codec.states(feats), x, rtol=1e-4, atol=1e-3)
    # features are standardised over the training set
    assert abs(feats.mean()) < 1e-3


def test_codec_resamples_back_to_the_training_length_and_accepts_ragged_lists() -> None:
    t = np.linspace(0, 1, 50)
    x = np.stack([np.c_[t * a, np.sin(t * a)] for a in (1.0, 2.0, 3.0)])
    codec = TrajectoryCodec.fit(x, 20, "states", "dim")
    back = codec.states(codec.features(x))
    assert back.shape == (3, 50, 2)
    np.testing.assert_allclose(back, x, atol=0.01)  # smooth curves survive 50 -> 20 -> 50
    ragged = [x[0], x[1, ::2]]
    assert codec.features(ragged).shape == (2, 40)
    with pytest.raises(ValueError, match="state dimensions"):
        codec.features(np.zeros((2, 10, 3)))


def test_codec_does_not_blow_up_constant_steps() -> None:
    x = np.zeros((4, 10, 1))
    x[:, 1:, 0] = np.arange(4)[:, None] * np.arange(1, 10)  # identical first state
    codec = TrajectoryCodec.fit(x, 10, "states", "step")
    assert np.all(np.abs(codec.features(x + 1e-9)) < 10)


def test_whitening_projection_gives_unit_variance_directions() -> None:
    rng = np.random.default_rng(2)
    x = rng.normal(size=(40, 6)) * np.array([100.0, 10.0, 1.0, 0.1, 0.0, 0.0])
    p = whitening_projection(x, rel_eps=0.0)
    assert p.shape == (6, 4)  # the two constant columns carry no direction
    np.testing.assert_allclose(((x - x.mean(0)) @ p).var(axis=0), 1.0, rtol=1e-6)


def test_one_hot_equals_torchs_for_a_row_of_indices_and_for_one() -> None:
    idx = torch.tensor([2, 0, 1, 2])
    assert torch.equal(one_hot(idx, 3), torch.nn.functional.one_hot(idx, 3).float())
    assert torch.equal(one_hot(torch.tensor(1), 3, torch.float64), torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64))
    grid = torch.tensor([[0, 2], [1, 1]])
    assert torch.equal(one_hot(grid, 3), torch.nn.functional.one_hot(grid, 3).float())
    for out in (one_hot(idx, 3)[0], one_hot(torch.tensor(2), 3)):
        out[0] = 5.0  # a copy: the cached identity is not changed through it
    assert torch.equal(one_hot(idx, 3)[0], torch.tensor([0.0, 0.0, 1.0]))
    assert torch.equal(one_hot(torch.tensor(2), 3), torch.tensor([0.0, 0.0, 1.0]))


def test_gumbel_at_temperature_one_skips_only_an_exact_division() -> None:
    logits = torch.randn(6, 3, generator=torch.Generator().manual_seed(0))
    a = gumbel_straight_through(logits, 1.0, torch.Generator().manual_seed(4))
    u = torch.rand(logits.shape, generator=torch.Generator().manual_seed(4)).clamp_(1e-10, 1.0 - 1e-7)
    soft = torch.softmax((logits - torch.log(-torch.log(u))) / 1.0, dim=-1)
    assert torch.equal(a, torch.nn.functional.one_hot(soft.argmax(-1), 3).float() - soft + soft)


def test_gumbel_straight_through_is_hard_forward_soft_backward() -> None:
    g = torch.Generator().manual_seed(0)
    logits = torch.tensor([[0.5, -0.2, 0.1], [3.0, 0.0, 0.0]], requires_grad=True)
    sample = gumbel_straight_through(logits, 1.0, g)
    assert torch.equal(sample.detach().sum(dim=1), torch.ones(2))
    assert set(sample.detach().flatten().tolist()) <= {0.0, 1.0}
    (sample * torch.tensor([1.0, 2.0, 3.0])).sum().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0


def _net() -> PecanNet:
    return PecanNet(12, 2, 2, 4, (8, 4), (4, 8), "tanh")


def test_network_shapes_bounds_and_deterministic_init() -> None:
    a, b = _net(), _net()
    init_linear_layers(a, torch.Generator().manual_seed(5))
    init_linear_layers(b, torch.Generator().manual_seed(5))
    for (k, v), w in zip(a.state_dict().items(), b.state_dict().values()):
        assert torch.equal(v, w), k
    x = torch.randn(7, 12) * 100
    z = a.style(x)
    assert z.shape == (7, 2) and torch.all(z.abs() <= 1)
    onehot = a.task_onehot(x)
    assert onehot.shape == (7, 2) and torch.equal(onehot.sum(1), torch.ones(7))
    assert a.decode(onehot, z).shape == (7, 12)


def test_classifier_corner_init_points_each_class_at_its_declared_corner() -> None:
    net = _net()
    declared = np.array([[1.0, 1.0], [-1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]])
    init_classifier(net.classifier, "corners", torch.Generator(), scale=2.0, corners=declared)
    assert torch.equal(net.classifier.weight.data, torch.tensor(declared, dtype=torch.float32) * 2.0)
    # without declared corners the start is random, as in the paper (not read from the numbering)
    a, b = torch.nn.Linear(2, 4), torch.nn.Linear(2, 4)
    init_classifier(a, "corners", torch.Generator().manual_seed(3))
    init_classifier(b, "random", torch.Generator().manual_seed(3))
    assert torch.equal(a.weight, b.weight) and torch.count_nonzero(a.weight) == 8


@pytest.mark.parametrize("activation", ["relu", "tanh", "elu"])
def test_run_mlp_equals_calling_the_sequential_values_and_gradients(activation: str) -> None:
    """The fast path (direct ATen calls for Linear/ReLU/Tanh, `forward` otherwise) must give the
    bits of `seq(x)`, forward and backward."""
    torch.manual_seed(0)
    seq = mlp([5, 16, 16, 3], activation)
    x = torch.randn(7, 5)
    expected = seq(x)
    grads_expected = torch.autograd.grad(expected.square().sum(), list(seq.parameters()))
    got = run_mlp(seq, x)
    grads_got = torch.autograd.grad(got.square().sum(), list(seq.parameters()))
    assert torch.equal(got, expected)
    assert all(torch.equal(a, b) for a, b in zip(grads_got, grads_expected))


def test_run_mlp_runs_other_layers_through_forward() -> None:
    seq = torch.nn.Sequential(torch.nn.Linear(2, 2), torch.nn.ReLU(inplace=True), torch.nn.Sigmoid())
    x = torch.randn(4, 2)
    assert torch.equal(run_mlp(seq, x), seq(x))
