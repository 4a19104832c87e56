"""`pecan-study protocol check PATH`: validate protocol files before a study uses them."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

protocol_app = typer.Typer(help="Study protocols (YAML files): check an experimenter's files.",
                           no_args_is_help=True)


@protocol_app.command("check")
def check_command(
    path: Optional[Path] = typer.Argument(
        None, help="A protocol file or a folder of them (default: the protocols directory in use: "
        "--protocols / $PECAN_STUDY_PROTOCOLS, else the shipped study/protocols)."),
) -> None:
    """Check protocol files fully: YAML, unknown keys at every level (with a did-you-mean), every
    field, task names, the questionnaire against the instrument's scales and items; FILL IN
    placeholders are warnings. Exits 1 if any file has an error (the app refuses to start then)."""
    from study.protocols import protocol_dir
    from study.protocols.check import check_path

    if path is None:
        try:
            path = protocol_dir()
        except ValueError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(1) from None
    reports = check_path(path)
    for report in reports:
        for line in report.errors:
            typer.echo(f"error: {line}", err=True)
        for line in report.warnings:
            typer.echo(f"warning: {line}", err=True)
        if not report.errors:
            p = report.protocol
            typer.echo(f"ok: {report.path}" + (f" ({p.id}: {p.title}; {len(report.warnings)} warning(s))" if p else ""))
    bad = sum(1 for r in reports if r.errors)
    if bad:
        typer.echo(f"{bad} of {len(reports)} protocol file(s) have errors", err=True)
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    """Add the `protocol` command group to the main app."""
    app.add_typer(protocol_app, name="protocol")
