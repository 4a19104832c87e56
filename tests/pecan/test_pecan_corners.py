"""Declared label corners: validation, numbering-independence bit for bit, and the paper's
random start when no corners are declared."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pecan import PecanConfig, train_pecan
from pecan.corners import canonical_order, check_label_corners
from pecan.metrics import monotonicity
from pecan.synthetic import make_toy_dataset, select_toy_training_set, toy_label_corners

QUICK = PecanConfig(n_tasks=2, style_dim=2, n_restarts=1, max_steps=150)


@pytest.fixture(scope="module")
def toy():
    ds = make_toy_dataset(n_per_axis=5, length=30)
    idx, labels = select_toy_training_set(ds, seed=1)
    return ds, idx, labels


def _renumber(labels: np.ndarray, corners: np.ndarray, perm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Class c becomes class perm[c]; the corners move with their classes."""
    new_labels = np.where(labels >= 0, perm[np.maximum(labels, 0)], -1)
    new_corners = np.empty_like(corners)
    new_corners[perm] = corners
    return new_labels, new_corners


def test_renumbered_classes_with_their_corners_give_the_same_model_bit_for_bit(toy) -> None:
    ds, idx, labels = toy
    corners = toy_label_corners(2)
    a = train_pecan(ds.states[idx], labels, QUICK, seed=2, label_corners=corners)
    perm = np.array([0, 3, 2, 1])  # swap classes 1 and 3, as in the issue
    labels_b, corners_b = _renumber(labels, corners, perm)
    b = train_pecan(ds.states[idx], labels_b, QUICK, seed=2, label_corners=corners_b)
    sa, sb = a.net.state_dict(), b.net.state_dict()
    for key in sa:
        if not key.startswith("classifier"):
            assert torch.equal(sa[key], sb[key]), key
    # the classifier answers in each caller's own numbering
    z = np.array([[0.3, -0.2], [-0.9, 0.9]])
    assert np.allclose(a.classify_styles(z), b.classify_styles(z)[:, perm])
    assert np.array_equal(a.encode_styles(ds.states), b.encode_styles(ds.states))


def test_declared_corners_in_product_order_keep_the_corner_start(toy) -> None:
    ds, idx, labels = toy
    with_corners = train_pecan(ds.states[idx], labels, QUICK.replace(max_steps=1), seed=0,
                               label_corners=toy_label_corners(2))
    w = with_corners.net.classifier.weight.detach().numpy()
    # one Adam step moves each weight by at most ~lr from its start at scale * corner
    assert np.allclose(w, QUICK.classifier_scale * toy_label_corners(2), atol=0.02)


def test_without_declared_corners_the_classifier_starts_at_random(toy) -> None:
    ds, idx, labels = toy
    a = train_pecan(ds.states[idx], labels, QUICK.replace(max_steps=1), seed=0)
    w = a.net.classifier.weight.detach().numpy() / QUICK.classifier_scale
    assert not np.allclose(np.abs(w), 1.0, atol=0.05)  # not the corners of the cube


@pytest.mark.slow
def test_renumbering_without_corners_keeps_the_quality_over_10_seeds(toy) -> None:
    ds, idx, labels = toy
    perm = np.array([0, 3, 2, 1])
    labels_b, _ = _renumber(labels, toy_label_corners(2), perm)
    cfg = QUICK.replace(max_steps=600)
    mono_a = [monotonicity(train_pecan(ds.states[idx], labels, cfg, seed=s).encode_styles(ds.states), ds.styles)
              for s in range(10)]
    mono_b = [monotonicity(train_pecan(ds.states[idx], labels_b, cfg, seed=s).encode_styles(ds.states), ds.styles)
              for s in range(10)]
    se = np.sqrt(np.var(mono_a, ddof=1) / 10 + np.var(mono_b, ddof=1) / 10)
    assert abs(np.mean(mono_a) - np.mean(mono_b)) <= se


@pytest.mark.parametrize(
    "corners, message",
    [
        (np.ones((4, 3)), "shape"),
        (np.ones((3, 2)), "shape"),
        (np.array([[-1.0, -1.0], [-1.0, 0.5], [1.0, -1.0], [1.0, 1.0]]), "classes \\[1\\]"),
        (np.array([[-1.0, -1.0], [1.0, 1.0], [1.0, -1.0], [1.0, 1.0]]), "classes 1 and 3"),
    ],
)
def test_bad_declared_corners_raise_naming_the_classes(toy, corners, message) -> None:
    ds, idx, labels = toy
    with pytest.raises(ValueError, match=message):
        train_pecan(ds.states[idx], labels, QUICK, label_corners=corners)


def test_canonical_order_sorts_classes_by_their_corner() -> None:
    corners = check_label_corners([[1, 1], [-1, -1], [1, -1], [-1, 1]], 4, 2)
    assert canonical_order(corners).tolist() == [1, 3, 2, 0]
