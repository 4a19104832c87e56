"""A protocol checked in full: what `pecan-study protocol check PATH` and the app's start run.

`parse_protocol` (`study.protocols.schema`) already refuses a bad field or an unknown key; here the
protocol is also checked against the questionnaire instrument (`surveys`): every scale it asks
exists, the instrument asks the same scales for this study (the session engine refuses a mismatch),
and every placeholder of those items (`{agent}`) has a word in the protocol's domain. Texts still
starting with `FILL IN` are warnings: a dry run may keep them, a real session may not.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from study.protocols.schema import Protocol, did_you_mean, parse_protocol, unknown_keys


@dataclass
class CheckReport:
    """The errors (the protocol cannot be used) and warnings (it can, but should be edited) of one file."""

    path: Path
    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    protocol: Optional[Protocol] = None


def instrument_problems(protocol: Protocol, instrument: Any = None) -> list[str]:
    """What keeps `protocol`'s questionnaires from being asked with `instrument` (default: the
    shipped `surveys/instrument.yaml`), one line each; empty when they agree."""
    import surveys

    try:
        inst = instrument if instrument is not None else surveys.load_instrument()
    except ValueError as exc:
        return [str(exc)]
    where = f"protocol file {protocol.path}: field"
    problems = []
    words = protocol.study_domain.words
    asked = [m for m in protocol.conditions if protocol.questionnaire.get(m)]
    for method in asked:
        for scale in protocol.questionnaire[method]:
            if scale not in inst.scales:
                problems.append(f"{where} 'questionnaire.{method}' lists the scale {scale!r}, which the instrument "
                                f"{inst.path} does not define{did_you_mean(scale, list(inst.scales))} "
                                f"(scales: {', '.join(inst.scales)})")
    if problems or not asked:
        return problems
    if protocol.id not in inst.studies:
        return [f"{where} 'questionnaire' asks scales, but the instrument {inst.path} has no study {protocol.id!r} "
                f"under 'studies' (add `{protocol.id}: {{scales: [...]}}` there; studies: {', '.join(inst.studies)})"]
    listed = inst.studies[protocol.id]
    for method in asked:
        if set(protocol.questionnaire[method]) != set(listed):
            problems.append(f"{where} 'questionnaire.{method}' lists scales {list(protocol.questionnaire[method])} "
                            f"but the instrument {inst.path} asks {list(listed)} in study {protocol.id!r}")
    import surveys.instrument as si

    for scale in listed:
        for item in inst.scales[scale].items:
            missing = [p for p in si.placeholders(item.text) if p not in words]
            if missing:
                problems.append(f"the instrument {inst.path}: item {item.id!r} uses {{{missing[0]}}}, which the "
                                f"{protocol.domain} domain does not define (words: {', '.join(words)})")
    return problems


def check_file(path: str | Path, instrument: Any = None) -> CheckReport:
    """Every problem of the protocol file at `path`: YAML, unknown keys (all of them, each with a
    did-you-mean), fields, tasks, the questionnaire against the instrument, a plan whose power
    analysis needs more participants than it plans; FILL IN as warnings."""
    from study.protocols import read_protocol_file

    path = Path(path)
    report = CheckReport(path)
    try:
        data = read_protocol_file(path)
    except ValueError as exc:
        report.errors.append(str(exc))
        return report
    unknown = [f"protocol file {path}: field '{f}' {problem}" for f, problem in unknown_keys(data)]
    report.errors.extend(unknown)
    if unknown:  # parse_protocol would stop at the first of them again
        return report
    try:
        protocol = parse_protocol(path, data)
    except ValueError as exc:
        report.errors.append(str(exc))
        return report
    report.protocol = protocol
    report.errors.extend(instrument_problems(protocol, instrument))
    if protocol.plan is not None:  # the plan's power analysis must give its planned n
        from study.plan import plan_markdown

        try:
            plan_markdown(protocol, data)
        except ValueError as exc:
            report.errors.append(str(exc))
    if protocol.texts is not None:
        report.warnings.extend(f"protocol file {path}: field '{f}' still starts with FILL IN: replace it before "
                               "a real session" for f in protocol.texts.unfilled)
    return report


def check_path(path: str | Path, instrument: Any = None) -> list[CheckReport]:
    """`check_file` of a file, or of every *.yaml file in a folder (sorted); a folder without
    protocol files, or a path that does not exist, is one report with that error."""
    path = Path(path)
    if path.is_dir():
        files = sorted(path.glob("*.yaml"))
        if not files:
            return [CheckReport(path, errors=[f"{path}: no protocol (*.yaml) file in this folder"])]
        return [check_file(f, instrument) for f in files]
    if not path.exists():
        return [CheckReport(path, errors=[f"{path}: no such file or folder"])]
    return [check_file(path, instrument)]
