"""Study protocols as data: one YAML file per study in this folder.

An experimenter edits the YAML files; code reads them through `load_protocol_data`. The session
engine (`study.engine`) turns a protocol into the steps a participant goes through.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from study.protocols.schema import Protocol, parse_protocol

PROTOCOL_DIR = Path(__file__).resolve().parent

__all__ = ["PROTOCOL_DIR", "Protocol", "available_protocols", "load_protocol", "load_protocol_data"]


def available_protocols() -> list[str]:
    """Ids of the protocols shipped in this folder (file stems), sorted."""
    return sorted(p.stem for p in PROTOCOL_DIR.glob("*.yaml"))


def load_protocol_data(study_id: str) -> dict[str, Any]:
    """The raw protocol mapping of `study_id`; ValueError listing the valid ids if unknown."""
    path = PROTOCOL_DIR / f"{study_id}.yaml"
    if not path.is_file():
        raise ValueError(
            f"unknown study {study_id!r}; valid studies: {', '.join(available_protocols())}"
        )
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    if not isinstance(data, dict) or "conditions" not in data:
        raise ValueError(f"protocol file {path} must be a mapping with a 'conditions' list")
    return data


def load_protocol(study_id: str) -> Protocol:
    """The validated, typed protocol of `study_id` (ValueError naming the file and the field)."""
    data = load_protocol_data(study_id)
    return parse_protocol(PROTOCOL_DIR / f"{study_id}.yaml", data)
