"""`pecan-study data ...`: build demonstration data sets (driving, robot, platforms)."""

from __future__ import annotations

import typer

data_app = typer.Typer(help="Build demonstration data sets.", no_args_is_help=True)


def register(app: typer.Typer) -> None:
    """Add the `data` group; its commands are defined in study.cli.data_driving / data_robot /
    data_platforms."""
    from study.cli import data_driving, data_platforms, data_robot

    data_driving.register(data_app)
    data_robot.register(data_app)
    data_platforms.register(data_app)
    app.add_typer(data_app, name="data")
