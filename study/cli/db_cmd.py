"""`pecan-study db init|info|export`: create or migrate, inspect and export the study database."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import typer

from study.cli.common import fail, short_path

if TYPE_CHECKING:
    from db.session import Engine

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
    from db.errors import DatabaseError
    from db.session import one_line

    try:
        yield
    except ValueError as exc:
        fail(one_line(exc))
    except DatabaseError as exc:
        fail(f"database error: {one_line(getattr(exc, 'orig', None) or exc)}")
    except OSError as exc:  # a file the command reads or writes (the database itself is checked)
        where = f"{short_path(exc.filename)}: " if getattr(exc, "filename", None) else ""
        fail(f"{where}{exc.strerror or one_line(exc)}")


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
    """Create the database, or migrate it to the latest schema version, then check it (every table
    and column; SQLite: quick_check). Refuses another program's SQLite file."""
    from db.session import current_revision, describe_url, init_db

    target = resolve_url(url)
    with db_errors():
        engine = init_db(target)
        revision = current_revision(engine)
        engine.dispose()
    typer.echo(f"database {describe_url(target)} is at schema version {revision}")


def info(url: UrlOption = None) -> None:
    """Show the schema version (Alembic revision), the schema check and the row count of every table.
    A database missing a table or column, or failing SQLite's quick_check, is refused."""
    from db.export import row_counts
    from db.session import current_revision, describe_url, head_revision

    with existing_engine(url) as engine:
        revision, head = current_revision(engine), head_revision()
        counts = row_counts(engine)
    typer.echo(f"database: {describe_url(resolve_url(url))}")
    note = "latest" if revision == head else f"latest is {head}: run `pecan-study db init`"
    typer.echo(f"schema version: {revision} ({note})")
    if revision == head:  # open_existing checked it: every table and column, SQLite's quick_check
        typer.echo("schema check: ok (every table and column present" +
                   (", quick_check ok)" if engine.dialect.name == "sqlite" else ")"))
    typer.echo("rows:")
    width = max(map(len, counts))
    for name, n in counts.items():
        typer.echo(f"  {name:<{width}}  {n:>8}")


def export(
    out: Annotated[Path, typer.Option("--out", help="Folder to write the CSV files into.")],
    url: UrlOption = None,
    study: Annotated[Optional[str], typer.Option(
        "--study", help="Only this study's rows (e.g. driving); default: every study.", show_default=False)] = None,
) -> None:
    """Write one long-format CSV per table plus data_dictionary.csv describing every column,
    and the analysis files: trials.csv (one row per attempt, no joins needed) with
    trials_dictionary.csv, dv_definitions.csv and instrument.csv. With --study, only the rows of
    that study (its sessions, their participants, attempts, answers and events)."""
    from db.export import export_csv, read_tables, study_tables
    from db.export_trials import export_analysis_files
    from surveys import load_instrument

    with db_errors():
        paths = export_csv(resolve_url(url), out, study=study)
        tables = read_tables(resolve_url(url))
        if study is not None:
            tables = study_tables(tables, study)
        paths += export_analysis_files(tables, out, load_instrument().rows())
    typer.echo(f"wrote {len(paths)} files to {out}: {', '.join(p.name for p in paths)}")


def _floats(text: Optional[str], n_max: int, what: str) -> list[float]:
    """'a' or 'a,b' -> finite numbers; ValueError naming `what` when malformed."""
    import math

    if text is None:
        return []
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise ValueError(f"{what} must be numbers separated by a comma, got {text!r}") from None
    if not 1 <= len(values) <= n_max:
        raise ValueError(f"{what} takes 1 to {n_max} numbers, got {text!r}")
    if not all(math.isfinite(x) for x in values):
        raise ValueError(f"{what} must be finite numbers, got {text!r}")
    return values


def _ints(text: Optional[str], n: int, what: str) -> list[int]:
    """'a,b' -> exactly `n` integers >= 0 that fit a database column; ValueError naming `what`."""
    from db import validation as v

    if text is None:
        return []
    parts = text.split(",")
    try:
        values = [int(x) for x in parts]
    except ValueError:
        raise ValueError(f"{what} must be {n} integers separated by a comma, got {text!r}") from None
    if len(values) != n:
        raise ValueError(f"{what} takes {n} integers, got {text!r}")
    return [v.integer(x, what, minimum=0) for x in values]


def add_attempt(
    target_id: Annotated[int, typer.Argument(help="Target id (see the targets table).")],
    kind: Annotated[str, typer.Option(help="click, slider, preview or query.")],
    latent: Annotated[Optional[str], typer.Option(help="Latent point 'z1' or 'z1,z2'.")] = None,
    query: Annotated[Optional[str], typer.Option(help="APReL query pair 'a,b' (pool indices).")] = None,
    choice: Annotated[Optional[int], typer.Option(help="APReL: 0 first preferred, 1 second.")] = None,
    real: Annotated[bool, typer.Option("--real/--preview", help="Real execution or preview.")] = True,
    success: Annotated[Optional[bool], typer.Option("--success/--failure", show_default=False)] = None,
    style_error: Annotated[Optional[float], typer.Option(help="Style error, task units.")] = None,
    url: UrlOption = None,
) -> None:
    """Enter an attempt by hand (e.g. one made while the app was down), numbered after the others."""
    from db import validation as v
    from db.clock import utcnow
    from db.recording import record_attempt
    from db.values import Attempt

    with db_errors():  # every number is checked before the database is opened
        v.integer(target_id, "target id", minimum=1)
        v.integer(choice, "--choice", minimum=0, maximum=1, optional=True)
        lat = _floats(latent, 2, "--latent") + [None, None]
        pair = _ints(query, 2, "--query") + [None, None]
        v.number(style_error, "--style-error")
        with existing_engine(url) as engine:
            rec = record_attempt(engine, target_id, Attempt(
                kind=kind, is_real=real, latent=(lat[0], lat[1]), query=(pair[0], pair[1]),
                choice=choice, success=success, style_error=style_error, details={"entered": "cli"},
            ), now=utcnow()).attempt
    typer.echo(f"recorded attempt {rec.number} on target {rec.target_id} (id {rec.id})")


def forget_token_key(
    url: UrlOption = None,
    yes: bool = typer.Option(False, "--yes", help="Confirm: every participant link must then be re-issued."),
) -> None:
    """Forget which link-token key the database's links were issued under, so that a new key
    (PECAN_STUDY_TOKEN_KEY / PECAN_STUDY_TOKEN_KEY_FILE) is accepted; links issued under the old
    key stop working (`pecan-study participants reissue CODE`)."""
    from db import tokens

    if not yes:
        fail("this makes every existing participant link invalid once another key is used; "
             "add --yes to go ahead")
    with existing_engine(url) as engine, db_errors():
        gone = tokens.forget_fingerprint(engine)
    typer.echo("forgot the database's token key fingerprint; the next process records its key"
               if gone else "the database had no token key fingerprint")


def register(app: typer.Typer) -> None:
    """Add the `db` command group to the main app."""
    group = typer.Typer(
        help="The study database: create or migrate, inspect, export; enter a missed attempt.",
        no_args_is_help=True,
    )
    group.command("init")(init)
    group.command("info")(info)
    group.command("export")(export)
    group.command("add-attempt")(add_attempt)
    group.command("forget-token-key")(forget_token_key)
    app.add_typer(group, name="db")
