"""The decoder-side training terms (`pecan.objectives`, `interp_weight`): hand-computed weights,
pairs within task groups, old checkpoints keeping the paper's losses in their config."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pecan import PecanConfig, PecanModel, train_pecan
from pecan.config import PAPER_LOSSES
from pecan.objectives import reconstruction_weights
from pecan.synthetic import make_toy_dataset, select_toy_training_set, toy_label_corners
from pecan.checkpoint import build_net
from pecan.network import init_linear_layers
from pecan.training import _full_batch_terms, _group_pairs, _interp_term, _loss_terms


def test_reconstruction_weights_are_inverse_within_group_variances_floored_and_normalised() -> None:
    # 2 steps x 2 state dims = 4 features; group 0 moves feature 0 by ±1 and feature 2 by ±2,
    # group 1 moves feature 1 by ±3 only; unmoved features get the floor.
    feats = np.array([
        [1.0, 0.0, 2.0, 0.0], [-1.0, 0.0, -2.0, 0.0],
        [0.0, 3.0, 0.0, 0.0], [0.0, -3.0, 0.0, 0.0],
    ])
    groups = np.array([0, 0, 1, 1])
    w = reconstruction_weights(feats, groups, state_dim=2, floor_fraction=0.1)
    # group 0: std per (step, dim) = [[1, 0], [2, 0]]; dim 0's largest is 2 -> floor 0.2;
    # dim 1 never moves in group 0 -> floored at 0.1 x the group's largest std (2) = 0.2
    raw0 = 1.0 / np.array([1.0, 0.2, 2.0, 0.2]) ** 2
    # group 1: std = [[0, 3], [0, 0]]; dim 1's largest is 3 -> floor 0.3; dim 0 never moves -> 0.3
    raw1 = 1.0 / np.array([0.3, 3.0, 0.3, 0.3]) ** 2
    raw = np.stack([raw0, raw0, raw1, raw1])
    assert np.allclose(w, raw / raw.mean())
    assert w.mean() == pytest.approx(1.0)


def test_a_dimension_moved_by_a_hair_is_floored_like_a_still_one() -> None:
    # one group, 1 step x 3 state dims: dim 0 moves by ±1, dim 1 by ±0.01 (1 % of dim 0, below
    # STILL_FRACTION), dim 2 never moves. Dims 1 and 2 are both floored at 0.1 x the group's
    # largest std (1): the hair no longer gets 1 / (0.1 x 0.01)² = 1e6 times dim 0's weight.
    from pecan.objectives import STILL_FRACTION

    assert STILL_FRACTION == 0.05
    feats = np.array([[1.0, 0.01, 0.0], [-1.0, -0.01, 0.0]])
    w = reconstruction_weights(feats, np.array([0, 0]), state_dim=3, floor_fraction=0.1)
    raw = 1.0 / np.array([1.0, 0.1, 0.1]) ** 2
    assert np.allclose(w, np.stack([raw, raw]) / raw.mean())
    # a dimension at 6 % of the largest spread still counts as moving: floored at 0.1 x its own
    feats[:, 1] = [0.06, -0.06]
    w = reconstruction_weights(feats, np.array([0, 0]), state_dim=3, floor_fraction=0.1)
    raw = 1.0 / np.array([1.0, 0.06, 0.1]) ** 2
    assert np.allclose(w, np.stack([raw, raw]) / raw.mean())


def test_interpolation_pairs_stay_within_a_group() -> None:
    first, second = _group_pairs(np.array([0, 0, 1, 1, 1]), 5)
    pairs = set(zip(first.tolist(), second.tolist()))
    assert pairs == {(0, 1), (1, 0), (2, 3), (2, 4), (3, 2), (3, 4), (4, 2), (4, 3)}


@pytest.mark.parametrize("weighted", [False, True])
def test_the_one_pass_step_gives_the_two_pass_terms_and_draws(weighted: bool) -> None:
    """The full-batch step decodes the demos and the interpolation mixes in one decoder pass: the
    same three losses (up to float rounding of the larger matrix product) and the same random
    draws as `_loss_terms` followed by `_interp_term`."""
    rng = np.random.default_rng(0)
    n, feats = 10, 12
    x = torch.from_numpy(rng.normal(size=(n, feats)).astype(np.float32))
    weights = torch.from_numpy(rng.uniform(0.5, 2, size=(n, feats)).astype(np.float32)) if weighted else None
    cfg = PecanConfig(n_tasks=2, style_dim=2, interp_samples=16)
    net = build_net(cfg, feats, 4)
    init_linear_layers(net, torch.Generator().manual_seed(1))
    lab_idx, lab_y = torch.tensor([0, 1, 5, 6]), torch.tensor([0, 1, 2, 3])
    pairs = _group_pairs(np.array([0] * 5 + [1] * 5), n)
    one, two = torch.Generator().manual_seed(7), torch.Generator().manual_seed(7)
    recon, ce, interp = _full_batch_terms(net, x, x, lab_idx, lab_y, cfg, one, weights, pairs, {})
    encoded: dict[str, torch.Tensor] = {}
    recon2, ce2 = _loss_terms(net, x, x, lab_idx, lab_y, cfg, two, weights, encoded)
    interp2 = _interp_term(net, x, x, pairs, cfg, two, weights, encoded)
    for a, b in ((recon, recon2), (ce, ce2), (interp, interp2)):
        assert float(a) == pytest.approx(float(b), rel=1e-5)
    assert torch.equal(torch.rand(3, generator=one), torch.rand(3, generator=two))  # same draws taken


@pytest.fixture(scope="module")
def toy_set():
    ds = make_toy_dataset(n_per_axis=4, length=20)
    idx, labels = select_toy_training_set(ds, seed=0, n_random_per_task=3)
    return ds.states[idx], labels


def test_the_paper_losses_are_the_old_training_and_the_terms_change_it(toy_set) -> None:
    x, labels = toy_set
    cfg = PecanConfig(n_tasks=2, style_dim=2, n_restarts=1, max_steps=60)
    paper = train_pecan(x, labels, cfg.replace(**PAPER_LOSSES), seed=0, label_corners=toy_label_corners(2))
    again = train_pecan(x, labels, cfg.replace(**PAPER_LOSSES), seed=0, label_corners=toy_label_corners(2))
    ours = train_pecan(x, labels, cfg, seed=0, label_corners=toy_label_corners(2))
    assert np.array_equal(paper.encode_styles(x), again.encode_styles(x))
    assert not np.array_equal(paper.encode_styles(x), ours.encode_styles(x))
    assert cfg.recon_scale == "cluster" and cfg.interp_weight == 1.0  # the library default


def test_a_checkpoint_from_before_the_terms_loads_with_the_paper_losses(toy_set, tmp_path) -> None:
    x, labels = toy_set
    cfg = PecanConfig(n_tasks=2, style_dim=2, n_restarts=1, max_steps=5)
    model = train_pecan(x, labels, cfg, seed=0)
    path = tmp_path / "old.pt"
    model.save(path)
    payload = torch.load(path, weights_only=True)
    payload["config"] = model.config.flat_dict()  # such files held the flat form
    for key in ("recon_scale", "recon_floor", "interp_weight", "interp_samples"):
        payload["config"].pop(key)
    torch.save(payload, path)
    old = PecanModel.load(path)
    assert old.config.recon_scale == "pooled" and old.config.interp_weight == 0.0
    assert np.array_equal(old.encode_styles(x), model.encode_styles(x))


@pytest.mark.parametrize("field, value", [("recon_scale", "whitened"), ("interp_weight", -1.0),
                                          ("interp_samples", 0), ("recon_floor", -0.1)])
def test_bad_term_settings_are_refused(field, value) -> None:
    with pytest.raises(ValueError, match=field):
        PecanConfig(n_tasks=2, style_dim=2, **{field: value})
