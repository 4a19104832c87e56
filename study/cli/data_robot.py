"""`pecan-study data` subcommand (filled in by the issue that owns it)."""

from __future__ import annotations

import typer


def register(data_app: typer.Typer) -> None:
    """Add this subcommand to the `data` group."""
