"""`pecan-study db init|info|export`: create or migrate, inspect and export the study database."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import typer

from study.cli.common import fail

if TYPE_CHECKING:
    from sqlalchemy import Engine

UrlOption = Annotated[
    Optional[str],
    typer.Option(
        "--url",
        help="Database URL (sqlite:///PATH or postgresql+psycopg://USER@HOST:PORT/DB); "
        "default: env PECAN_STUDY_DB_URL, else sqlite:///data/study.sqlite.",
        show_default=False,
    ),
]


def resolve_url(url: Optional[str]) -> str:
    """The URL given on the command line, else the default (env, then data/study.sqlite)."""
    from db.session import default_url

    return url or default_url()


@contextlib.contextmanager
def db_errors() -> Iterator[None]:
    """Turn bad input and database failures into a one-line `error: ...` and exit status 1."""
    from sqlalchemy.exc import SQLAlchemyError

    from db.session import one_line

    try:
        yield
    except ValueError as exc:
        fail(one_line(exc))
    except SQLAlchemyError as exc:
        fail(f"database error: {one_line(getattr(exc, 'orig', None) or exc)}")


@contextlib.contextmanager
def existing_engine(url: Optional[str]) -> Iterator[Engine]:
    """An engine on an existing database (never creates one), disposed afterwards."""
    from db.session import open_existing

    with db_errors():
        engine = open_existing(resolve_url(url))
        try:
            yield engine
        finally:
            engine.dispose()


def init(url: UrlOption = None) -> None:
    """Create the database, or migrate it to the latest schema version."""
    from db.session import current_revision, describe_url, init_db

    target = resolve_url(url)
    with db_errors():
        engine = init_db(target)
        revision = current_revision(engine)
        engine.dispose()
    typer.echo(f"database {describe_url(target)} is at schema version {revision}")


def info(url: UrlOption = None) -> None:
    """Show the schema version (Alembic revision) and the row count of every table."""
    from sqlalchemy import func, select

    from db.models import Base
    from db.session import current_revision, describe_url, head_revision

    with existing_engine(url) as engine:
        revision, head = current_revision(engine), head_revision()
        with engine.connect() as conn:
            counts = {
                t.name: conn.execute(select(func.count()).select_from(t)).scalar_one()
                for t in Base.metadata.sorted_tables
            }
    typer.echo(f"database: {describe_url(resolve_url(url))}")
    note = "latest" if revision == head else f"latest is {head}: run `pecan-study db init`"
    typer.echo(f"schema version: {revision} ({note})")
    typer.echo("rows:")
    width = max(map(len, counts))
    for name, n in counts.items():
        typer.echo(f"  {name:<{width}}  {n:>8}")


def export(
    out: Annotated[Path, typer.Option("--out", help="Folder to write the CSV files into.")],
    url: UrlOption = None,
) -> None:
    """Write one long-format CSV per table plus data_dictionary.csv describing every column."""
    from db.export import export_csv

    with db_errors():
        paths = export_csv(resolve_url(url), out)
    typer.echo(f"wrote {len(paths)} files to {out}: {', '.join(p.name for p in paths)}")


def register(app: typer.Typer) -> None:
    """Add the `db` command group to the main app."""
    group = typer.Typer(
        help="The study database: create or migrate, inspect, export.", no_args_is_help=True
    )
    group.command("init")(init)
    group.command("info")(info)
    group.command("export")(export)
    app.add_typer(group, name="db")
