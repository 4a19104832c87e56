"""PECAN checkpoints: one torch file holding weights, config, normaliser, lengths, format version.

Layout (a dict, loaded with `torch.load(weights_only=True)`, so no pickled code is executed):
  format: "pecan-model", format_version: int, method: str, config: PecanConfig.to_dict(),
  codec: TrajectoryCodec.to_dict() (normalisation, internal and original length, state dim),
  n_label_classes: int, info: TrainingInfo.to_dict(), state_dict: the network's tensors,
  standardizer: ClusterStandardizer.to_dict() or None (format version 2; version 1 files, written
  before the style encoder's cluster standardisation existed, load with
  style_normalization="pooled").
Every way a file can fail to fit raises `CheckpointError` (a ValueError) naming the file.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import torch

from .clusters import ClusterStandardizer
from .codec import TrajectoryCodec
from .config import PAPER_LOSSES, PecanConfig
from .model import PecanModel, TrainingInfo
from .network import PecanNet

FORMAT = "pecan-model"
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)


class CheckpointError(ValueError):
    """A checkpoint file is unreadable, of another format or version, or does not fit its config."""


def build_net(
    config: PecanConfig, n_features: int, n_label_classes: int, n_encoder_inputs: int | None = None
) -> PecanNet:
    """The (uninitialised) network a config and a data shape call for.

    torch's layer constructors draw from the global RNG; it is restored afterwards (weights are
    set from an explicit generator by the trainer, or loaded from a checkpoint).
    """
    with torch.random.fork_rng(devices=[]):
        return PecanNet(
            n_features=n_features,
            n_tasks=config.n_tasks,
            style_dim=config.style_dim,
            n_classes=n_label_classes,
            encoder_hidden=config.encoder_hidden,
            decoder_hidden=config.decoder_hidden,
            activation=config.activation,
            n_encoder_inputs=n_encoder_inputs,
            n_style_inputs=2 * n_features if config.style_normalization == "both" else None,
        )


def save_checkpoint(model: PecanModel, path: str | Path) -> None:
    """Write `model` to `path` atomically (a temporary file in the same folder, then a rename)."""
    path = Path(path)
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "method": model.method,
        "config": model.config.to_dict(),
        "codec": model.codec.to_dict(),
        "n_label_classes": model.n_label_classes,
        "n_encoder_inputs": None if model.net.input_projection is None else model.net.input_projection.shape[1],
        "info": model.info.to_dict(),
        "standardizer": None if model.standardizer is None else model.standardizer.to_dict(),
        "state_dict": {k: v.detach().clone() for k, v in model.net.state_dict().items()},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        torch.save(payload, tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def read_payload(path: str | Path) -> dict[str, Any]:
    """The raw checkpoint dict, after checking that it is a PECAN file of the current version."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint file at {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a damaged file
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(exc).__name__}: {exc})") from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(f"{path}: not a PECAN checkpoint (format {found!r}, expected {FORMAT!r})")
    version = payload.get("format_version")
    if version not in READABLE_VERSIONS:
        raise CheckpointError(
            f"{path}: checkpoint format version {version!r}; this code reads versions "
            f"{', '.join(map(str, READABLE_VERSIONS))}"
        )
    missing = [k for k in ("config", "codec", "n_label_classes", "state_dict") if k not in payload]
    if missing:
        raise CheckpointError(f"{path}: checkpoint lacks {missing}")
    return payload


def load_checkpoint(path: str | Path) -> PecanModel:
    """Rebuild a `PecanModel` from `path`; shape mismatches are listed in the error."""
    payload = read_payload(path)
    try:
        config_data = dict(payload["config"])
        if payload["format_version"] == 1:  # written before cluster standardisation existed
            config_data.setdefault("style_normalization", "pooled")
        # Files written before the decoder-side training terms existed were trained with the
        # paper's losses: say so in their config rather than fill in today's defaults.
        for key, value in PAPER_LOSSES.items():
            config_data.setdefault(key, value)
        config = PecanConfig.from_dict(config_data)
        codec = TrajectoryCodec.from_dict(payload["codec"])
        stored_std = payload.get("standardizer")
        standardizer = None if stored_std is None else ClusterStandardizer.from_dict(stored_std)
        if (standardizer is None) != (config.style_normalization == "pooled"):
            raise ValueError(
                f"style_normalization={config.style_normalization!r} but the cluster "
                f"statistics are {'missing' if standardizer is None else 'present'}"
            )
        if standardizer is not None and standardizer.centroids.shape[1] != codec.n_features:
            raise ValueError(
                f"cluster statistics have {standardizer.centroids.shape[1]} features; the "
                f"normaliser has {codec.n_features}"
            )
        n_classes = int(payload["n_label_classes"])
        n_in = payload.get("n_encoder_inputs")
        n_in = None if n_in is None else int(n_in)
    except (ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{path}: invalid config or normaliser ({exc})") from exc
    net = build_net(config, codec.n_features, n_classes, n_in)
    expected = {k: tuple(v.shape) for k, v in net.state_dict().items()}
    stored = payload["state_dict"]
    if not isinstance(stored, dict):
        raise CheckpointError(f"{path}: state_dict is a {type(stored).__name__}, not a dict")
    found = {k: tuple(v.shape) for k, v in stored.items() if isinstance(v, torch.Tensor)}
    problems = [f"missing {k}" for k in expected if k not in found]
    problems += [f"unexpected {k}" for k in found if k not in expected]
    problems += [
        f"{k}: stored {found[k]}, config implies {expected[k]}"
        for k in expected
        if k in found and found[k] != expected[k]
    ]
    if problems:
        raise CheckpointError(f"{path}: weights do not match the stored config: " + "; ".join(problems))
    net.load_state_dict(stored)
    info_data = payload.get("info") or {}
    info = TrainingInfo(**{k: v for k, v in info_data.items() if k in TrainingInfo.__dataclass_fields__})
    return PecanModel(
        net, config, codec, n_classes, method=str(payload.get("method", "pecan")), info=info,
        standardizer=standardizer,
    )
