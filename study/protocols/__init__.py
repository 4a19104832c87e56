"""Study protocols as data: one YAML file per study in this folder.

An experimenter edits the YAML files; code reads them through `load_protocol_data`. The session
engine (`study.engine`) turns a protocol into the steps a participant goes through.

A file is checked when it is read: a YAML syntax error, a repeated key or text that is not UTF-8
raises ValueError naming the file, line and column; `parse_protocol` then checks every field
(every number finite). `check_all_protocols()` validates every shipped file at app start.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import yaml

from study.protocols.schema import Protocol, parse_protocol

PROTOCOL_DIR = Path(__file__).resolve().parent
MAX_PROTOCOL_BYTES = 1_000_000  # a protocol is a few kB; anything this big is not one

__all__ = [
    "PROTOCOL_DIR", "Protocol", "available_protocols", "check_all_protocols", "load_protocol",
    "load_protocol_data", "read_protocol_file", "study_domains",
]


class _UniqueKeyLoader(yaml.SafeLoader):
    """yaml.SafeLoader that refuses a key given twice in one mapping (PyYAML keeps the last)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, yaml.Mark] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                hash(key)
            except TypeError:
                continue  # the base class reports unhashable keys
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} appears twice (first on line {seen[key].line + 1})",
                    key_node.start_mark,
                )
            seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)


def _yaml_problem(path: Path, exc: yaml.YAMLError) -> ValueError:
    """A one-line ValueError with the file, line and column (1-based) of a YAML error."""
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    where = f" line {mark.line + 1} column {mark.column + 1}" if mark is not None else ""
    problem = getattr(exc, "problem", None) or str(exc)
    context = getattr(exc, "context", None)
    detail = f"{context}: {problem}" if context and problem != str(exc) else problem
    return ValueError(f"protocol file {path}{where}: {' '.join(str(detail).split())}")


def read_protocol_file(path: str | Path) -> dict[str, Any]:
    """The raw mapping in a protocol YAML file; ValueError naming the file (and line and column)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_PROTOCOL_BYTES:
            raise ValueError(f"protocol file {path} is {size} bytes; the limit is {MAX_PROTOCOL_BYTES}")
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"protocol file {path}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise ValueError(f"protocol file {path}: {exc.strerror or exc}") from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        raise _yaml_problem(path, exc) from None
    if not isinstance(data, dict) or "conditions" not in data:
        raise ValueError(f"protocol file {path} must be a mapping with a 'conditions' list")
    return data


def available_protocols() -> list[str]:
    """Ids of the protocols shipped in this folder (file stems), sorted."""
    return sorted(p.stem for p in PROTOCOL_DIR.glob("*.yaml"))


def load_protocol_data(study_id: str) -> dict[str, Any]:
    """The raw protocol mapping of `study_id`; ValueError listing the valid ids if unknown."""
    path = PROTOCOL_DIR / f"{study_id}.yaml"
    if not isinstance(study_id, str) or "/" in study_id or not path.is_file():
        raise ValueError(
            f"unknown study {study_id!r}; valid studies: {', '.join(available_protocols())}"
        )
    return read_protocol_file(path)


# parsed protocols by (file, content digest): a session engine opens the protocol on every page
# and every simulated participant; an edited file has another digest and is parsed again
_PARSED: dict[tuple[Path, bytes], Protocol] = {}


def load_protocol(study_id: str) -> Protocol:
    """The validated, typed protocol of `study_id` (ValueError naming the file and the field).

    A file whose bytes were parsed before gives the same (frozen) `Protocol` object again."""
    path = PROTOCOL_DIR / f"{study_id}.yaml"
    try:
        key = (path, hashlib.sha256(path.read_bytes()).digest()) if isinstance(study_id, str) and "/" not in study_id else None
    except OSError:
        key = None  # load_protocol_data names the problem
    if key is not None and key in _PARSED:
        return _PARSED[key]
    protocol = parse_protocol(path, load_protocol_data(study_id))
    if key is not None:
        _PARSED[key] = protocol
    return protocol


def study_domains() -> dict[str, Any]:
    """The study domain (`study.domain.StudyDomain`: tasks, style names, units, tolerances) of
    every shipped protocol that loads, by study id: what the report reads for its labels."""
    out = {}
    for study_id in available_protocols():
        try:
            out[study_id] = load_protocol(study_id).study_domain
        except ValueError:
            continue  # a broken protocol file is reported by check_all_protocols
    return out


def check_all_protocols() -> list[str]:
    """Validate every shipped protocol; the one-line problem of each bad file (empty: all good)."""
    problems = []
    for study_id in available_protocols():
        try:
            load_protocol(study_id)
        except ValueError as exc:
            problems.append(str(exc))
    return problems
