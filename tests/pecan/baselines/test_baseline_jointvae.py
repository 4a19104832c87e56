"""Joint VAE baseline: presets, reconstruction bound, determinism, checkpoints, bad input."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from pecan.baselines.jointvae import JointVAEModel, jointvae_config, train_jointvae

_spec = importlib.util.spec_from_file_location("segma_tests", Path(__file__).with_name("test_baseline_segma.py"))
_mod = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_mod)
toy_set = _mod.toy_set


@pytest.fixture(scope="module")
def data() -> tuple[np.ndarray, np.ndarray]:
    x, tasks, _ = toy_set()
    return x, tasks


def _cfg(preset: str):
    return jointvae_config(2, 2, preset, max_steps=900, capacity_steps=400, n_restarts=1)


def test_low_preset_reconstructs_the_training_set_within_a_bound(data) -> None:
    x, _ = data
    model = train_jointvae(x, _cfg("low"), seed=0)
    err = np.mean((model.reconstruct(x) - x) ** 2)
    assert err < 0.02 * np.var(x)  # stated bound: MSE below 2 % of the data variance


def test_presets_trade_reconstruction_for_structure(data) -> None:
    x, _ = data
    low = train_jointvae(x, _cfg("low"), seed=0)
    high = train_jointvae(x, _cfg("high"), seed=0)
    err_low = np.mean((low.reconstruct(x) - x) ** 2)
    err_high = np.mean((high.reconstruct(x) - x) ** 2)
    assert err_low < err_high  # the high preset squeezes the continuous channel
    for m in (low, high):
        assert m.encode_styles(x).shape == (len(x), 2)
        assert set(m.encode_tasks(x)) <= {0, 1}
        assert m.decode(np.zeros(2)).shape == (2, *x.shape[1:])


def test_jointvae_is_deterministic_and_round_trips(data, tmp_path) -> None:
    x, _ = data
    a = train_jointvae(x, _cfg("high"), seed=3)
    b = train_jointvae(x, _cfg("high"), seed=3)
    assert np.array_equal(a.encode_styles(x), b.encode_styles(x))
    a.save(tmp_path / "jv.pt")
    c = JointVAEModel.load(tmp_path / "jv.pt")
    assert np.array_equal(c.decode(np.ones(2), task=1), a.decode(np.ones(2), task=1))
    assert c.config.preset == "high"


def test_jointvae_bad_input_is_named(data, tmp_path) -> None:
    x, _ = data
    with pytest.raises(ValueError, match="valid presets: low, high"):
        jointvae_config(2, 2, "medium")
    with pytest.raises(ValueError, match="needs a cfg"):
        train_jointvae(x)
    from pecan.baselines.segma import SegmaConfig, train_segma

    path = tmp_path / "segma.pt"
    train_segma(x, np.zeros(len(x), int), SegmaConfig(2, 2, max_steps=50, min_steps=50)).save(path)
    with pytest.raises(ValueError, match="holds a 'segma' model"):
        JointVAEModel.load(path)


def test_configs_name_a_bad_field() -> None:
    from pecan.baselines.segma import SegmaConfig

    with pytest.raises(ValueError, match="n_restarts must be an integer >= 1"):
        jointvae_config(2, 2, "low", n_restarts=0).validate()
    with pytest.raises(ValueError, match="n_steps must be >= 2"):
        SegmaConfig(2, 2, n_steps=1).validate()
    with pytest.raises(ValueError, match="lr must be > 0"):
        SegmaConfig(2, 2, lr=0.0).validate()
