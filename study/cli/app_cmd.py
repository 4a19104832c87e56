"""`pecan-study app`: start the study app (the same as `make app`: scripts/run_app.sh)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import typer

from study.cli.common import fail

RUN_APP = Path(__file__).resolve().parents[2] / "scripts" / "run_app.sh"


def app_command(
    port: int = typer.Option(8501, "--port", help="Port of the app (http://localhost:PORT)."),
) -> None:
    """Start the study app: the experimenter console at http://localhost:PORT, participants via
    their ?token= links. Runs scripts/run_app.sh (as `make app` does) with this Python."""
    if not 1 <= port <= 65535:
        fail(f"--port must be 1-65535, got {port}")
    if not RUN_APP.is_file():
        fail(f"{RUN_APP} is missing: start the app from a checkout of the repository (make app)")
    env = {**os.environ, "PORT": str(port), "PY": sys.executable}
    os.execvpe("bash", ["bash", str(RUN_APP)], env)  # the app replaces this process (Ctrl-C stops it)


def register(app: typer.Typer) -> None:
    """Add the `app` command to the main app."""
    app.command("app")(app_command)
