"""Study protocols as data: one YAML file per study in the protocols directory.

The directory is the experimenter's: `$PECAN_STUDY_PROTOCOLS` (or the CLI's `--protocols DIR`,
which sets it) names it; unset, the protocols shipped in this folder are used. Code reads the files
through `load_protocol_data` / `load_protocol`; the session engine (`study.engine`) turns a
protocol into the steps a participant goes through.

A file is checked when it is read: a YAML syntax error, a repeated key or text that is not UTF-8
raises ValueError naming the file, line and column; `parse_protocol` then checks every field
(every number finite, no unknown key at any level) and `load_protocol` the questionnaire against
the instrument (`study.protocols.check`). `check_all_protocols()` validates every file of the
directory at app start; `pecan-study protocol check PATH` does the same for any file or folder.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

import yaml

from study.protocols.schema import Protocol, parse_protocol

PROTOCOL_DIR = Path(__file__).resolve().parent  # the shipped protocols
PROTOCOLS_ENV = "PECAN_STUDY_PROTOCOLS"  # the experimenter's protocols directory, if set
MAX_PROTOCOL_BYTES = 1_000_000  # a protocol is a few kB; anything this big is not one

__all__ = [
    "PROTOCOL_DIR", "PROTOCOLS_ENV", "Protocol", "available_protocols", "check_all_protocols", "load_protocol",
    "load_protocol_data", "protocol_dir", "read_protocol_file", "study_domains",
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


def protocol_dir() -> Path:
    """The protocols directory: `$PECAN_STUDY_PROTOCOLS` if set, else the shipped one
    (ValueError if the variable names no directory)."""
    raw = os.environ.get(PROTOCOLS_ENV, "").strip()
    if not raw:
        return PROTOCOL_DIR
    folder = Path(raw).expanduser()
    if not folder.is_dir():
        raise ValueError(f"{PROTOCOLS_ENV}={raw}: not a directory (it should hold the protocol YAML files)")
    return folder.resolve()


def available_protocols() -> list[str]:
    """Ids of the protocols in the protocols directory (file stems), sorted."""
    return sorted(p.stem for p in protocol_dir().glob("*.yaml"))


def load_protocol_data(study_id: str) -> dict[str, Any]:
    """The raw protocol mapping of `study_id`; ValueError listing the valid ids if unknown."""
    path = protocol_dir() / f"{study_id}.yaml"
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

    Its questionnaire is checked against the instrument (`study.protocols.check`). A file whose
    bytes were parsed before gives the same (frozen) `Protocol` object again."""
    path = protocol_dir() / f"{study_id}.yaml"
    try:
        key = (path, hashlib.sha256(path.read_bytes()).digest()) if isinstance(study_id, str) and "/" not in study_id else None
    except OSError:
        key = None  # load_protocol_data names the problem
    if key is not None and key in _PARSED:
        return _PARSED[key]
    protocol = parse_protocol(path, load_protocol_data(study_id))
    from study.protocols.check import instrument_problems  # (imports surveys)

    problems = instrument_problems(protocol)
    if problems:
        raise ValueError(problems[0])
    if key is not None:
        _PARSED[key] = protocol
    return protocol


def study_domains() -> dict[str, Any]:
    """The study domain (`study.domain.StudyDomain`: tasks, style names, units, tolerances) of
    every protocol of the directory that loads, by study id: what the report reads for its labels."""
    out = {}
    for study_id in available_protocols():
        try:
            out[study_id] = load_protocol(study_id).study_domain
        except ValueError:
            continue  # a broken protocol file is reported by check_all_protocols
    return out


def check_all_protocols() -> list[str]:
    """Validate every protocol of the directory; the one-line problem of each bad file (empty:
    all good; an unusable directory or one without protocols is a problem too)."""
    try:
        ids = available_protocols()
    except ValueError as exc:
        return [str(exc)]
    if not ids:
        return [f"the protocols directory {protocol_dir()} holds no protocol (*.yaml) file"]
    problems = []
    for study_id in ids:
        try:
            load_protocol(study_id)
        except ValueError as exc:
            problems.append(str(exc))
    return problems
