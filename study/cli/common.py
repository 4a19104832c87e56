"""Helpers shared by the CLI commands: one-line errors and exit codes."""

from __future__ import annotations

from typing import NoReturn

import typer


def fail(message: str, code: int = 1) -> NoReturn:
    """Print a one-line error naming the problem to stderr and exit with a non-zero status."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)
