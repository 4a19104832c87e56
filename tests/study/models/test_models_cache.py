"""The study models' cache, settings check and latent box (`study.models`)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from study import models as ms
from study.engine.resources import LoadedModel
from study.models import loading, paths


def test_stale_driving_model_cache_is_retrained(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path))
    ms.driving_model_path().write_bytes(b"not a checkpoint")
    ms.driving_model_path().with_suffix(".json").write_text("{}")
    trained = []
    monkeypatch.setattr(loading, "ensure_driving_model", lambda progress=None, force=False, requested_at=None: trained.append(force) or ms.driving_model_path())
    with pytest.raises(ValueError):  # the retrained file is still this fake one: the error surfaces
        ms.load_driving_resources()
    assert trained == [False, True]


def test_interface_coordinate_maps_onto_the_latent_box_of_the_extremes() -> None:
    """The square's corners decode the box spanned by the labelled extremes' codes, not ±1."""
    latent_box = ms.latent_box

    class _Model:
        def encode_styles(self, trajs):
            return np.asarray(trajs)[:, 0, :2]

        def decode(self, z, task=None):
            z = np.asarray(z, dtype=float)
            out = np.stack([np.tile(z, (3, 1)), np.tile(z + 10.0, (3, 1))])
            return out if task is None else out[task]

    demos = np.array([[[-0.5, -0.4]], [[0.6, 0.7]], [[0.9, 0.9]], [[-0.2, 0.1]]]).repeat(3, axis=1)
    low, high = latent_box(_Model(), demos, np.array([0, 3, -1, 1]))  # the unlabelled 0.9 is ignored
    assert low == [-0.5, -0.4] and high == [0.6, 0.7]
    loaded = LoadedModel(_Model(), {"a": 0, "b": 1}, np.array(low), np.array(high))
    np.testing.assert_allclose(loaded.to_latent(np.array([-1.0, 1.0])), [-0.5, 0.7])
    np.testing.assert_allclose(loaded.to_latent(np.array([0.0, 0.0])), [0.05, 0.15])
    np.testing.assert_allclose(loaded.decode_task(np.array([1.0, -1.0]), "b")[0], [10.6, 9.6])
    # no box: the coordinate is the latent itself
    np.testing.assert_allclose(LoadedModel(_Model(), {"a": 0}).to_latent(np.array([1.0, -1.0])), [1.0, -1.0])
    with pytest.raises(ValueError, match="no labelled demos"):
        latent_box(_Model(), demos, np.array([-1, -1, -1, -1]))


def test_cached_driving_model_is_retrained_when_its_settings_changed(tmp_path: Path) -> None:
    """A driving model cached under other settings (other overrides, another library default, or
    none recorded) is not reused."""
    path = tmp_path / "driving_pecan.pt"
    assert not ms.cached_driving_model_is_current(path)
    path.write_bytes(b"weights")
    sidecar = paths.sidecar(path)
    sidecar.write_text(json.dumps({"task_index": {}}))  # cached before settings were recorded
    assert not ms.cached_driving_model_is_current(path)
    sidecar.write_text(json.dumps({"config_overrides": ms.DRIVING_STUDY_CONFIG}))  # no full config
    assert not ms.cached_driving_model_is_current(path)
    current = ms.driving_study_config(2).flat_dict()  # the form sidecars had before the config's groups
    sidecar.write_text(json.dumps({"config": {**current, "activation": "tanh"}}))  # other overrides
    assert not ms.cached_driving_model_is_current(path)
    sidecar.write_text(json.dumps({"config": {**current, "seq_len": 15}}))  # another library default
    assert not ms.cached_driving_model_is_current(path)
    sidecar.write_text(json.dumps({"config": current}))
    assert ms.cached_driving_model_is_current(path)
    # a model prepared before the removed options went: they are recorded at the value it had
    old = {**current, "style_centre": "mean", "measure_transfer_weight": 1.0}
    sidecar.write_text(json.dumps({"config": old}))
    assert ms.cached_driving_model_is_current(path)
    sidecar.write_text(json.dumps({"config": {**old, "style_centre": "labelled"}}))  # cannot run: retrained
    assert not ms.cached_driving_model_is_current(path)
    grouped = ms.driving_study_config(2).to_dict()  # what the study writes now
    sidecar.write_text(json.dumps({"config": grouped}))
    assert ms.cached_driving_model_is_current(path)
    grouped["optim"]["max_steps"] = 500
    sidecar.write_text(json.dumps({"config": grouped}))
    assert not ms.cached_driving_model_is_current(path)
    sidecar.write_text("{not json")
    assert not ms.cached_driving_model_is_current(path)
