"""The one checkpoint format of every method in `pecan`: a torch file, written atomically.

Layout (a dict, loaded with `torch.load(weights_only=True)`, so no pickled code is executed):
  format: "pecan-model", format_version: 3, family: "pecan" | "segma" | "jointvae" (which model
  class reads it), method: the benchmark name ("pecan", "ours-l", "segma", "jointvae-high", ...),
  config: the method's config `to_dict()` (PECAN: grouped since the config's groups; files with
  the flat form load unchanged), codec: `TrajectoryCodec.to_dict()`, info:
  `TrainingInfo.to_dict()`, state_dict: the network's tensors, and the family's own entries
  (PECAN: n_label_classes, n_encoder_inputs, standardizer).
Older files load unchanged (`read_payload` converts them in memory; the file is never rewritten):
  - "pecan-model" version 1 and 2 (PECAN only, no family): version 1 predates the style encoder's
    cluster standardisation and loads with style_normalization="pooled"; a config without the
    decoder-side terms loads with the paper's losses (`PAPER_LOSSES`).
  - "pecan-baseline-checkpoint" version 1 (SeGMA and Joint VAE before the shared stack): its
    model_type is the family, its per-dimension or per-step normaliser becomes the codec.
Every way a file can fail to fit raises `CheckpointError` (a ValueError) naming the file.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

import torch
from torch import nn

from atomic_files import write_atomic

from .clusters import ClusterStandardizer
from .codec import TrajectoryCodec
from .config import PAPER_LOSSES, PecanConfig, canonical_dict
from .model import PecanModel
from .network import PecanNet
from .stack import TrainingInfo

FORMAT = "pecan-model"
FORMAT_VERSION = 3
READABLE_VERSIONS = (1, 2, 3)
LEGACY_BASELINE_FORMAT = "pecan-baseline-checkpoint"  # SeGMA / Joint VAE files, version 1
FAMILIES = {"pecan": ("pecan.model", "PecanModel"), "segma": ("pecan.baselines.segma", "SegmaModel"),
            "jointvae": ("pecan.baselines.jointvae", "JointVAEModel")}


class CheckpointError(ValueError):
    """A checkpoint file is unreadable, of another format or version, or does not fit its config."""


class MissingCheckpoint(CheckpointError, FileNotFoundError):
    """No file at the checkpoint's path."""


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
            task_activations=config.task_activations,
        )


def save_checkpoint(model: Any, path: str | Path) -> None:
    """Write `model` (a `pecan.base.MethodModel`) to `path` atomically: a temporary file in the same
    folder, then a rename, so a crash never leaves a half-written checkpoint."""
    path = Path(path)
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "family": model.family,
        "method": model.method,
        "config": model.config.to_dict(),
        "codec": model.codec.to_dict(),
        "info": model.info.to_dict(),
        **model.checkpoint_fields(),
        "state_dict": {k: v.detach().clone() for k, v in model.net.state_dict().items()},
    }
    write_atomic(path, lambda tmp: torch.save(payload, tmp), fsync=False)


def read_payload(path: str | Path) -> dict[str, Any]:
    """The checkpoint dict in the current layout, after checking its format and version (older
    files converted in memory, see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise MissingCheckpoint(f"{path}: no checkpoint file (it does not exist)")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a damaged file
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(exc).__name__}: {exc})") from exc
    if isinstance(payload, dict) and payload.get("format") == LEGACY_BASELINE_FORMAT:
        payload = _from_legacy_baseline(payload, path)
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(f"{path}: not a PECAN checkpoint (format {found!r}, expected {FORMAT!r})")
    version = payload.get("format_version")
    if version not in READABLE_VERSIONS:
        raise CheckpointError(
            f"{path}: checkpoint format version {version!r}; this code reads versions "
            f"{', '.join(map(str, READABLE_VERSIONS))}"
        )
    payload.setdefault("family", "pecan")  # versions 1 and 2 held PECAN models only
    missing = [k for k in ("config", "codec", "state_dict") if k not in payload]
    if payload["family"] == "pecan" and "n_label_classes" not in payload:
        missing.append("n_label_classes")
    if missing:
        raise CheckpointError(f"{path}: checkpoint lacks {missing}")
    return payload


def _from_legacy_baseline(data: dict[str, Any], path: Path) -> dict[str, Any]:
    """A "pecan-baseline-checkpoint" (version 1) dict in the current layout."""
    if data.get("version") != 1:
        raise CheckpointError(f"{path}: baseline checkpoint format version {data.get('version')!r}; "
                              "this code reads version 1")
    try:
        codec = TrajectoryCodec.from_legacy_dict(data["codec"]).to_dict()
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: invalid normaliser ({exc})") from exc
    kind = data.get("model_type")
    return {"format": FORMAT, "format_version": FORMAT_VERSION, "family": kind, "method": kind,
            "config": data.get("config"), "codec": codec, "info": data.get("info") or {},
            "state_dict": data.get("state_dict")}


def load_checkpoint(path: str | Path, family: str | None = None) -> Any:
    """The model stored at `path`, of the class its family names (`family` given: that one only)."""
    payload = read_payload(path)
    found = payload["family"]
    if family is not None and found != family:
        raise CheckpointError(f"{path}: holds a {found!r} model, not {family!r}")
    if found not in FAMILIES:
        raise CheckpointError(f"{path}: holds an unknown model family {found!r}; known: {', '.join(FAMILIES)}")
    module, name = FAMILIES[found]
    return getattr(importlib.import_module(module), name).from_checkpoint(payload, Path(path))


def load_weights(net: nn.Module, stored: object, path: str | Path) -> nn.Module:
    """Load `stored` into `net`; CheckpointError listing every missing, unexpected or misshapen tensor."""
    expected = {k: tuple(v.shape) for k, v in net.state_dict().items()}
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
    return net


def pecan_from_payload(payload: dict[str, Any], path: Path) -> PecanModel:
    """Rebuild a `PecanModel` from a checked payload; shape mismatches are listed in the error."""
    try:
        # the flat form of files from before the config's groups, or the grouped form; the removed
        # options load at the value they had before their removal and are refused otherwise
        config_data = canonical_dict(payload["config"])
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
        starts = payload.get("task_starts")
        starts = None if starts is None else torch.as_tensor(starts, dtype=torch.float64).numpy()
        if (starts is None) != (config.representation != "actions"):
            raise ValueError(f"representation={config.representation!r} but the task start states are "
                             f"{'missing' if starts is None else 'present'}")
    except (ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{path}: invalid config or normaliser ({exc})") from exc
    net = load_weights(build_net(config, codec.n_features, n_classes, n_in), payload["state_dict"], path)
    return PecanModel(
        net, config, codec, n_classes, method=str(payload.get("method", "pecan")),
        info=TrainingInfo.from_dict(payload.get("info")),
        standardizer=standardizer, task_starts=starts,
    )
