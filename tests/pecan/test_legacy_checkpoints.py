"""Old checkpoints (participants' stored models) still load and compute what they computed.

The files in tests/pecan/data/legacy/ were written by the code before the shared stack (commit
a82976f): SeGMA and Joint VAE in the "pecan-baseline-checkpoint" format (version 1, one with the
per-step normaliser), PECAN in "pecan-model" version 2; legacy_outputs.npz holds what each model
computed then on the same trajectories and styles.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from pecan.checkpoint import FORMAT_VERSION, CheckpointError, read_payload
from pecan.methods import load_model

LEGACY = Path(__file__).with_name("data") / "legacy"
NAMES = {"segma_v1": "SegmaModel", "segma_perstep_v1": "SegmaModel", "jointvae_v1": "JointVAEModel",
         "pecan_v2": "PecanModel"}


@pytest.fixture(scope="module")
def ref() -> dict[str, np.ndarray]:
    return dict(np.load(LEGACY / "legacy_outputs.npz"))


@pytest.mark.parametrize("name", list(NAMES))
def test_an_old_checkpoint_loads_and_computes_what_it_did(name: str, ref) -> None:
    model = load_model(LEGACY / f"{name}.pt")
    assert type(model).__name__ == NAMES[name]
    x, z = ref["x"], ref["z"]
    assert np.array_equal(model.encode_tasks(x), ref[f"{name}/tasks"])
    # old baselines resampled with np.interp, the shared codec with a matrix: equal to rounding
    # (measured: styles identical, states within 1.2e-15)
    np.testing.assert_allclose(model.encode_styles(x), ref[f"{name}/styles"], rtol=0, atol=1e-6)
    # the networks compute in float32, whose matrix kernels round differently on another CPU: the
    # same checkpoint decoded on an AMD EPYC host differs from the reference (written on another
    # host) by up to 1.8e-7 (2.9e-5 relative); moving one weight of SeGMA's first layer by 1 % of
    # the largest weight moves its decoded states by 1.1e-2
    np.testing.assert_allclose(np.stack([model.decode(row) for row in z]), ref[f"{name}/decoded"], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(model.reconstruct(x), ref[f"{name}/reconstructed"], rtol=1e-5, atol=1e-5)


def test_an_old_checkpoint_saved_again_is_the_current_format_and_the_same_model(tmp_path, ref) -> None:
    for name in NAMES:
        old = load_model(LEGACY / f"{name}.pt")
        path = tmp_path / f"{name}.pt"
        old.save(path)
        payload = read_payload(path)
        assert payload["format_version"] == FORMAT_VERSION and payload["family"] == old.family
        again = load_model(path)
        assert again.config.to_dict() == old.config.to_dict()  # what a study sidecar binds
        assert np.array_equal(again.encode_styles(ref["x"]), old.encode_styles(ref["x"]))


def test_a_baseline_file_of_an_unknown_version_or_family_is_named(tmp_path) -> None:
    data = torch.load(LEGACY / "segma_v1.pt", weights_only=True)
    future = tmp_path / "future.pt"
    torch.save({**data, "version": 7}, future)
    with pytest.raises(CheckpointError, match="future.pt: baseline checkpoint format version 7"):
        load_model(future)
    odd = tmp_path / "odd.pt"
    torch.save({**data, "model_type": "vqvae"}, odd)
    with pytest.raises(CheckpointError, match="odd.pt: holds an unknown model family 'vqvae'"):
        load_model(odd)
    from pecan.baselines.jointvae import JointVAEModel

    copy = tmp_path / "segma.pt"
    shutil.copy(LEGACY / "segma_v1.pt", copy)
    with pytest.raises(CheckpointError, match="holds a 'segma' model, not 'jointvae'"):
        JointVAEModel.load(copy)
