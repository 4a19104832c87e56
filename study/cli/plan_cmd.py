"""`pecan-study plan --study ID`: write (and register) a study's analysis plan before enrollment."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from study.cli.db_cmd import db_errors, resolve_url


def plan(
    study: Annotated[str, typer.Option("--study", help="Study id whose protocol declares a plan.")],
    out: Annotated[Optional[Path], typer.Option(
        "--out", help="Markdown file to write (default: plans/<study>-plan.md).")] = None,
    url: Annotated[Optional[str], typer.Option(
        "--url", help="Also register the plan in this database (sqlite:///PATH or postgresql+"
        "psycopg://...); default: env PECAN_STUDY_DB_URL, else sqlite:///data/study.sqlite.",
        show_default=False)] = None,
    no_register: Annotated[bool, typer.Option(
        "--no-register", help="Only write the Markdown file; do not touch a database.")] = False,
    pilot: Annotated[Optional[str], typer.Option(
        "--pilot", metavar="URL", help="Check the plan's pilot d_z and CI against this pilot "
        "database (as the report computes them); refuse if they differ by more than 0.005.")] = None,
    amend: Annotated[Optional[str], typer.Option(
        "--amend", metavar="REASON", help="The plan is frozen (a participant enrolled) and the "
        "protocol changed: record the change as a dated amendment with this reason.")] = None,
) -> None:
    """Write the study's registered analysis plan (hypotheses, alpha, correction, sample size and
    its power analysis, stopping rule) as Markdown with its content hash, and register it in the
    database. Until the first participant enrolls the plan may be rewritten; the first
    enrollment freezes it, and a later change of the protocol is refused unless recorded with
    --amend REASON (the report lists amendments). Exits 1 with one line on any problem."""
    from db.clock import utcnow
    from db.session import init_db
    from study.plan import check_pilot, markdown_hash, plan_markdown, register_plan
    from study.protocols import load_protocol, load_protocol_data

    with db_errors():
        protocol = load_protocol(study)
        data = load_protocol_data(study)
        markdown = plan_markdown(protocol, data)
        checked = check_pilot(protocol, pilot) if pilot is not None else None
        if amend is not None and no_register:
            raise ValueError("--amend records the amendment in the database: drop --no-register")
        registration = None
        if not no_register:
            engine = init_db(resolve_url(url))
            try:
                registration = register_plan(engine, protocol, data, now=utcnow(), amend=amend)
            finally:
                engine.dispose()
        target = out or Path("plans") / f"{study}-plan.md"
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(markdown, encoding="utf-8")
    digest = markdown_hash(markdown)
    if checked is not None:
        typer.echo(checked)
    typer.echo(f"wrote {target} (content hash {digest})")
    if registration is not None:
        frozen = (f"; frozen since {registration.frozen_at:%Y-%m-%d %H:%M} UTC"
                  if registration.frozen_at else "; not frozen yet (frozen at the first enrollment)")
        changes = f" ({', '.join(registration.changes)})" if registration.changes else ""
        typer.echo(f"plan {registration.status}{changes} in the database{frozen}")


def register(app: typer.Typer) -> None:
    """Add the `plan` command to the main app."""
    app.command("plan")(plan)
