"""The method registry: names, the labels each method is given, and loading any checkpoint."""

from __future__ import annotations

import numpy as np
import pytest

from pecan.interface import StyleModel
from pecan.measured import StyleMeasure
from pecan.methods import METHODS, get_method, load_model, training_labels


def _toy(n_per_task: int = 4, length: int = 10) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.linspace(0, 1, length)
    trajs, tasks, labels = [], [], []
    for task in (0, 1):
        for i, (a, b) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)][:n_per_task]):
            cols = [(1 + a) * t, b * t**2] if task == 0 else [-(1 + b) * t, a * np.sin(t)]
            trajs.append(np.stack(cols, 1))
            tasks.append(task)
            labels.append(i)
    return np.stack(trajs), np.asarray(tasks), np.asarray(labels)


def test_registry_names_and_supervision() -> None:
    assert list(METHODS) == ["pecan", "pecan-paper", "pecan-no-corners", "pecan-measured", "ours-l", "ours-x", "segma",
                             "jointvae-low", "jointvae-high"]
    kinds = {name: spec.labels for name, spec in METHODS.items()}
    assert kinds == {"pecan": "extremes", "pecan-paper": "extremes", "pecan-no-corners": "extremes",
                     "pecan-measured": "extremes", "ours-l": "none", "ours-x": "intermediate", "segma": "tasks",
                     "jointvae-low": "none", "jointvae-high": "none"}
    assert [n for n, s in METHODS.items() if s.selection == "intermediate"] == ["ours-x"]
    style, tasks = np.array([0, 1, -1, 3]), np.array([0, 0, 1, 1])
    assert training_labels(METHODS["segma"], style, tasks).tolist() == [0, 0, 1, 1]
    assert training_labels(METHODS["ours-l"], style, tasks).tolist() == [-1] * 4
    assert training_labels(METHODS["pecan"], style, tasks).tolist() == [0, 1, -1, 3]
    with pytest.raises(ValueError, match="unknown method 'segmaa'; valid methods: pecan, pecan-paper, pecan-no-corners, pecan-measured, ours-l"):
        get_method("segmaa")


@pytest.mark.parametrize("name", list(METHODS))
def test_every_method_trains_saves_and_loads_back_through_load_model(name: str, tmp_path) -> None:
    x, tasks, style_labels = _toy()
    spec = METHODS[name]
    measure = None
    if spec.uses_measure:  # the toy's two state columns' final values stand in for a style
        measure = StyleMeasure(lambda s, k: s[:, -1, :], list(tasks), [1.0, 1.0])
    model = spec(x, training_labels(spec, style_labels, tasks), n_tasks=2, style_dim=2, seed=0, max_steps=40,
                 style_measure=measure)
    assert isinstance(model, StyleModel)
    path = tmp_path / f"{name}.pt"
    model.save(path)
    loaded = load_model(path)
    assert type(loaded) is type(model)
    assert np.allclose(loaded.encode_styles(x), model.encode_styles(x))
    assert loaded.decode(np.zeros(2)).shape == (2, *x.shape[1:])


def test_pecan_no_corners_ignores_the_declared_corners() -> None:
    """pecan-no-corners given the corners trains as pecan without them (a random classifier start),
    and differs from pecan given them."""
    x, _, style_labels = _toy()
    corners = np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]][: style_labels.max() + 1], dtype=float)
    kw = dict(n_tasks=2, style_dim=2, seed=0, max_steps=5)
    blind = METHODS["pecan-no-corners"](x, style_labels, label_corners=corners, **kw).encode_styles(x)
    without = METHODS["pecan"](x, style_labels, **kw).encode_styles(x)
    told = METHODS["pecan"](x, style_labels, label_corners=corners, **kw).encode_styles(x)
    assert np.array_equal(blind, without) and not np.allclose(blind, told)


def test_a_method_that_needs_the_measure_says_so_without_one() -> None:
    x, tasks, style_labels = _toy()
    with pytest.raises(ValueError, match="pecan-measured needs the environment's differentiable style measure"):
        METHODS["pecan-measured"](x, style_labels, n_tasks=2, style_dim=2, seed=0, max_steps=5)


def test_load_model_names_a_bad_file(tmp_path) -> None:
    with pytest.raises(ValueError, match="does not exist"):
        load_model(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_text("garbage")
    with pytest.raises(ValueError, match="bad.pt: not a readable checkpoint"):
        load_model(bad)
