"""Where the study's trained models are cached: `$PECAN_STUDY_MODELS_DIR`, else `data/models`
under the project root."""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def models_dir() -> Path:
    """Where trained models are cached."""
    return Path(os.environ.get("PECAN_STUDY_MODELS_DIR", ROOT / "data" / "models"))


def driving_model_path() -> Path:
    """The driving PECAN checkpoint (shared by every driving and follow-up participant)."""
    return models_dir() / "driving_pecan.pt"


def robot_model_dir(code: str) -> Path:
    """The folder of participant `code`'s robot models (`pecan.pt`, `segma.pt`, `meta.json`)."""
    return models_dir() / "robot" / code


def sidecar(path: Path) -> Path:
    """The JSON sidecar of a checkpoint (training indices, labels, task map, full config)."""
    return path.with_suffix(".json")
