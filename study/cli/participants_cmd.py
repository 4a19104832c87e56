"""`pecan-study participants add|list|withdraw`: enroll pseudonymous participants."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from study.cli.db_cmd import UrlOption, db_errors, existing_engine, resolve_url


def add(
    code: Annotated[str, typer.Argument(help="Pseudonymous participant code, e.g. P07.")],
    study: Annotated[str, typer.Option("--study", help="Study id: robot, driving or followup.")],
    url: UrlOption = None,
    seed: Annotated[
        Optional[int],
        typer.Option(help="Seed of the session's random draws; default: derived from the code."),
    ] = None,
) -> None:
    """Register a participant in a study and print the counterbalanced condition order."""
    from db.models import utcnow
    from db.repository import ensure_study, register_participant
    from db.session import init_db
    from study.protocols import load_protocol_data

    with db_errors():
        protocol = load_protocol_data(study)  # unknown study: lists the valid ids
        engine = init_db(resolve_url(url))
        try:
            now = utcnow()
            ensure_study(engine, study, str(protocol.get("title") or study), protocol["conditions"], now=now)
            reg = register_participant(engine, code, study, seed=seed, now=now)
        finally:
            engine.dispose()
    order = " -> ".join(reg.condition_order)
    typer.echo(f"registered {reg.code} in {reg.study_id} (session {reg.session_id}, seed {reg.seed})")
    typer.echo(f"condition order {reg.order_index}: {order}")
    typer.echo(f"resume token: {reg.token}")


def list_(
    study: Annotated[Optional[str], typer.Option("--study", help="Only this study.")] = None,
    url: UrlOption = None,
) -> None:
    """List enrolled participants with their condition order and status."""
    from db.repository import list_sessions

    with existing_engine(url) as engine:
        sessions = list_sessions(engine, study)
    if not sessions:
        typer.echo("no participants" + (f" in study {study}" if study else ""))
        return
    rows = [("code", "study", "#", "order", "status", "enrolled (UTC)")]
    rows += [
        (
            s.participant.code + (" (sim)" if s.simulated else ""),
            s.study_id,
            str(s.enrollment_index),
            f"{s.order_index}: {' -> '.join(s.condition_order)}",
            s.status,
            s.created_at.strftime("%Y-%m-%d %H:%M"),
        )
        for s in sessions
    ]
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        typer.echo("  ".join(cell.ljust(w) for cell, w in zip(r, widths)).rstrip())


def withdraw(
    code: Annotated[str, typer.Argument(help="Participant code.")],
    url: UrlOption = None,
) -> None:
    """Mark a participant withdrawn: rows are kept, later orders rebalance without them."""
    from db.models import utcnow
    from db.repository import withdraw_participant

    with existing_engine(url) as engine:
        withdraw_participant(engine, code, now=utcnow())
    typer.echo(f"withdrew {code}")


def _parse_answers(pairs: list[str]) -> dict[str, int]:
    """ITEM=VALUE pairs -> {item: value}; ValueError naming a malformed pair or value."""
    answers: dict[str, int] = {}
    for pair in pairs:
        item, sep, value = pair.partition("=")
        if not sep or not item:
            raise ValueError(f"answer {pair!r} is not ITEM=VALUE")
        try:
            answers[item] = int(value)
        except ValueError:
            raise ValueError(f"answer to {item!r} must be an integer 1-7, got {value!r}") from None
    return answers


def answers(
    code: Annotated[str, typer.Argument(help="Participant code.")],
    pairs: Annotated[list[str], typer.Argument(help="Answers as ITEM=VALUE (VALUE 1-7).")],
    study: Annotated[str, typer.Option("--study", help="Study id the participant is in.")],
    method: Annotated[str, typer.Option("--method", help="Method the items are about.")],
    url: UrlOption = None,
) -> None:
    """Enter Likert answers by hand (e.g. from a paper questionnaire); all or nothing is stored."""
    from db.models import utcnow
    from db.repository import find_session, save_questionnaire
    from surveys import load_instrument

    with db_errors():
        given = _parse_answers(pairs)
        items = {item.id: item for item in load_instrument().items_for(study, method)}
        unknown = sorted(set(given) - set(items))
        if unknown:
            raise ValueError(
                f"item(s) not asked in study {study!r}: {', '.join(unknown)}; "
                f"valid items: {', '.join(items)}"
            )
        with existing_engine(url) as engine:
            session = find_session(engine, code, study)
            if method not in session.condition_order:
                raise ValueError(
                    f"method {method!r} is not a condition of {code} "
                    f"({', '.join(session.condition_order)})"
                )
            n = save_questionnaire(
                engine, session.id, method, given, {i: items[i].scale for i in given}, now=utcnow()
            )
    typer.echo(f"saved {n} answer(s) of {code} about {method}")


def register(app: typer.Typer) -> None:
    """Add the `participants` command group to the main app."""
    group = typer.Typer(
        help="Enroll, list and withdraw pseudonymous participants; enter paper answers.",
        no_args_is_help=True,
    )
    group.command("add")(add)
    group.command("list")(list_)
    group.command("withdraw")(withdraw)
    group.command("answers")(answers)
    app.add_typer(group, name="participants")
