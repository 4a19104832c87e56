"""The `pecan-study` command line.

Each command group lives in its own module under `study.cli` and exposes `register(app)`; heavy
libraries (torch, highway-env, pybullet) are imported inside the commands so `--help` stays fast.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from typing import Optional

import typer

app = typer.Typer(
    name="pecan-study",
    help="PECAN study platform: database, data sets, benchmark, report, pilots and the study app. "
    "Start the app (experimenter console and participant pages) with `pecan-study app` or `make app`.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

# Modules that add commands; each defines register(app: typer.Typer) -> None.
COMMAND_MODULES = (
    "study.cli.db_cmd",
    "study.cli.participants_cmd",
    "study.cli.data_cmd",
    "study.cli.benchmark_cmd",
    "study.cli.report_cmd",
    "study.cli.pilot_cmd",
    "study.cli.app_cmd",
    "study.cli.protocol_cmd",
    "study.cli.plan_cmd",
)


@app.callback()
def _options(
    protocols: Optional[Path] = typer.Option(
        None, "--protocols", metavar="DIR", file_okay=False, dir_okay=True, exists=True,
        help="The folder of protocol YAML files to use (sets $PECAN_STUDY_PROTOCOLS for this command and the app it "
        "starts); default: $PECAN_STUDY_PROTOCOLS, else the shipped study/protocols."),
) -> None:
    """Options of every command."""
    if protocols is not None:
        from study.protocols import PROTOCOLS_ENV

        os.environ[PROTOCOLS_ENV] = str(protocols.resolve())

for _name in COMMAND_MODULES:
    importlib.import_module(_name).register(app)


def main() -> None:
    """Console entry point."""
    app()
