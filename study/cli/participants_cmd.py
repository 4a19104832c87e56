"""`pecan-study participants add|list|reissue|withdraw|delete|answers`: enroll pseudonymous
participants.

Links: the database keeps only a keyed hash of each link's token (`db.tokens`), so `add` prints
the link once and `reissue CODE` prints a new one (the old link stops working); `list` cannot
show links.
"""

from __future__ import annotations

from pathlib import Path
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
    """Register a participant in a study; print the counterbalanced condition order and the link.

    The link is shown only now (the database keeps a keyed hash of its token); a lost link is
    replaced with `participants reissue CODE`. Its base is $PECAN_STUDY_BASE_URL, else
    http://localhost:$PORT (the app's port, default 8501).
    """
    from db.clock import utcnow
    from db.enrollment import ensure_study, register_participant
    from db.session import init_db
    from study.plan import ensure_plan
    from study.protocols import load_protocol, load_protocol_data

    from db import validation as v

    with db_errors():
        v.participant_code(code)  # checked before the database is created or opened
        v.integer(seed, "--seed", minimum=0, optional=True)
        protocol = load_protocol_data(study)  # unknown study: lists the valid ids
        engine = init_db(resolve_url(url))
        try:
            now = utcnow()
            ensure_study(engine, study, str(protocol.get("title") or study), protocol["conditions"], now=now)
            # a declared analysis plan is registered now if it is not yet (this enrollment
            # freezes it); a protocol changed after the freeze is refused
            plan = ensure_plan(engine, load_protocol(study), protocol, now=now)
            reg = register_participant(engine, code, study, seed=seed, now=now)
        finally:
            engine.dispose()
    order = " -> ".join(reg.condition_order)
    if plan is not None and plan.frozen_at is None:
        typer.echo(f"analysis plan {plan.status} and now frozen (content hash {plan.plan_hash})")
    typer.echo(f"registered {reg.code} in {reg.study_id} (session {reg.session_id}, seed {reg.seed})")
    typer.echo(f"condition order {reg.order_index}: {order}")
    from study.app.links import participant_link

    typer.echo(f"resume token: {reg.token}")
    typer.echo(f"participant link: {participant_link(reg.token)}")
    typer.echo("(shown once: the database keeps only a hash; `participants reissue CODE` makes a new link)")


def reissue(
    code: Annotated[str, typer.Argument(help="Participant code.")],
    study: Annotated[Optional[str], typer.Option("--study", help="Study id (needed if the code is in several).")] = None,
    url: UrlOption = None,
) -> None:
    """Issue a new participant link for CODE and print it; the old link stops working at once.

    Use it when a link was lost (links are shown once: the database keeps only a keyed hash).
    """
    from db import validation as v
    from db.clock import utcnow
    from db.enrollment import reissue_token
    from study.app.links import participant_link

    with db_errors():
        v.participant_code(code)
        with existing_engine(url) as engine:
            token = reissue_token(engine, code, study, now=utcnow())
    typer.echo(f"new link for {code} (the previous link no longer works):")
    typer.echo(f"participant link: {participant_link(token)}")


def list_(
    study: Annotated[Optional[str], typer.Option("--study", help="Only this study.")] = None,
    url: UrlOption = None,
) -> None:
    """List enrolled participants with their condition order and status.

    Links are not listed: the database keeps only a keyed hash of each token. A lost link is
    replaced with `participants reissue CODE` (the old one then stops working).
    """
    from db.study_sessions import list_sessions

    with existing_engine(url) as engine:
        sessions = list_sessions(engine, study)
    if not sessions:
        typer.echo("no participants" + (f" in study {study}" if study else ""))
        return
    rows = [("code", "study", "#", "order", "status", "enrolled (UTC)")]
    rows += [
        (
            s.code + (" (sim)" if s.simulated else ""),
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
    typer.echo("links are shown once (at registration); a new one: pecan-study participants reissue CODE")


def withdraw(
    code: Annotated[str, typer.Argument(help="Participant code.")],
    url: UrlOption = None,
) -> None:
    """Mark a participant withdrawn: rows are kept, later orders rebalance without them."""
    from db.clock import utcnow
    from db.enrollment import withdraw_participant

    with existing_engine(url) as engine:
        withdraw_participant(engine, code, now=utcnow())
    typer.echo(f"withdrew {code}")


def reinstate(
    code: Annotated[str, typer.Argument(help="Participant code.")],
    url: UrlOption = None,
) -> None:
    """Undo `withdraw`: the participant counts again and continues where they were."""
    from db.enrollment import reinstate_participant
    from db.clock import utcnow

    with existing_engine(url) as engine:
        n = reinstate_participant(engine, code, now=utcnow())
    typer.echo(f"reinstated {code} ({n} session(s))")


def delete(
    code: Annotated[str, typer.Argument(help="Participant code.")],
    yes: Annotated[bool, typer.Option("--yes", help="Confirm: this cannot be undone.")] = False,
    also: Annotated[
        Optional[list[Path]],
        typer.Option("--also", help="Another file or folder of this participant to remove "
                     "(their robot data set, recordings); repeatable."),
    ] = None,
    url: UrlOption = None,
) -> None:
    """Delete a participant: their database rows, trained models and the files given with --also.

    Unlike `withdraw` nothing is kept. Models live in $PECAN_STUDY_MODELS_DIR (default data/models).
    """
    from db import validation as v
    from db.enrollment import delete_participant, participant_exists
    from study.cli.common import fail, file_errors
    from db.clock import utcnow
    from study.models import models_dir
    from study.privacy import erase_participant_files

    with db_errors():
        v.participant_code(code)
    if not yes:
        fail(f"deleting {code} cannot be undone; pass --yes to confirm")
    with existing_engine(url) as engine:
        in_db = participant_exists(engine, code)
        if in_db:
            delete_participant(engine, code, now=utcnow())
    with db_errors(), file_errors():  # files too when the rows were deleted earlier (the console)
        erased = erase_participant_files(code, models_dir(), also or ())
    rows = "database rows" if in_db else "no database rows (none left)"
    typer.echo(f"deleted {code}: {rows} and {len(erased.paths)} file(s)/folder(s)"
               + "".join(f"\n  removed {p}" for p in erased.paths))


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
    from db.clock import utcnow
    from db.questionnaires import save_questionnaire
    from db.study_sessions import find_session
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
        help="Enroll, list, re-issue links, withdraw and delete pseudonymous participants; enter paper answers.",
        no_args_is_help=True,
    )
    group.command("add")(add)
    group.command("list")(list_)
    group.command("reissue")(reissue)
    group.command("withdraw")(withdraw)
    group.command("reinstate")(reinstate)
    group.command("delete")(delete)
    group.command("answers")(answers)
    app.add_typer(group, name="participants")
