"""`pecan-study pilot`: run simulated participants through a protocol's session engine, then report."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from study.cli.common import fail, url_or_deprecated_db
from study.protocols import study_domains


def _params(model: str, overrides: dict):
    """The named participant model with the options that were given (None = keep the preset's)."""
    from study.simulated.params import preset

    base = preset(model)
    return base.replace(**{k: v for k, v in overrides.items() if v is not None})


def _fmt(name: str, v: dict) -> str:
    if v["mean"] is None:
        return f"{name} n/a"
    return f"{name} {v['mean']:.2f}" + (f" ± {v['se']:.2f}" if v["se"] is not None else "")


def pilot(
    protocol: str = typer.Option(..., "--protocol", help="Protocol id: robot, driving or followup."),
    participants: int = typer.Option(10, "--participants", help="Number of simulated participants."),
    seed: int = typer.Option(0, "--seed", help="Master seed: participants' targets and every random choice they make."),
    url: Optional[str] = typer.Option(None, "--url", help="Database URL (default: sqlite:///data/pilot-<protocol>-<seed>.sqlite).",
                                      show_default=False),
    summary: Optional[Path] = typer.Option(None, "--summary", help="Write the per-method JSON summary here."),
    report_dir: Optional[Path] = typer.Option(None, "--report-dir", help="Report folder (default: reports/pilot-<protocol>-<seed>)."),
    no_report: bool = typer.Option(False, "--no-report", help="Skip the statistics report."),
    allow_live: bool = typer.Option(False, "--allow-live", help="Allow writing into the live study database."),
    fresh: bool = typer.Option(False, "--fresh", help="Delete an existing SQLite pilot file first."),
    workers: int = typer.Option(1, "--workers", help="Run sessions in this many processes."),
    participant_model: str = typer.Option("typical", "--participant-model", help="typical, careful, sloppy or forgetful."),
    perception_noise: Optional[float] = typer.Option(None, help="Sd of perceived styles (normalised units)."),
    click_noise: Optional[float] = typer.Option(None, help="Sd of click / slider motor noise (canonical units)."),
    rationality: Optional[float] = typer.Option(None, help="APReL responder's softmax beta (per normalised unit)."),
    memory: Optional[bool] = typer.Option(None, "--memory/--no-memory", help="Remember earlier targets' clicks."),
    practice_attempts: Optional[int] = typer.Option(None, help="Actions per practice block before it is skipped."),
    max_previews: Optional[int] = typer.Option(None, help="Robot: previews per target before executing."),
    item_noise: Optional[float] = typer.Option(None, help="Sd of questionnaire item noise (Likert points)."),
    db: Optional[str] = typer.Option(None, "--db", hidden=True, help="Deprecated alias of --url."),
) -> None:
    """Pilot a study with simulated participants through the same session engine as the app.

    Writes a separate SQLite file by default, never the live database unless --allow-live, then the
    statistics report and (with --summary) the JSON summary. See docs/pilot.md.
    """
    db = url_or_deprecated_db(url, db)
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from study.simulated.pilot import PilotError, run_pilot
    from study.simulated.summary import summarize, write_summary

    try:
        params = _params(participant_model, {
            "perception_noise": perception_noise, "click_noise": click_noise, "rationality": rationality,
            "memory": memory, "practice_attempts": practice_attempts, "max_previews": max_previews,
            "item_noise": item_noise,
        })
    except ValueError as exc:
        fail(str(exc))
    columns = (TextColumn("pilot {task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("{task.fields[code]}"))
    try:
        with Progress(*columns, transient=False) as bar:
            task = bar.add_task(protocol, total=participants, code="")
            result = run_pilot(
                protocol, participants, seed, db, params, allow_live=allow_live, fresh=fresh, workers=workers,
                progress=lambda done, total, code: bar.update(task, completed=done, code=code),
            )
    except (PilotError, ValueError) as exc:  # ValueError: e.g. an unusable --url location
        fail(str(exc))
    typer.echo(f"{len(result.codes)} simulated participants of {result.protocol} in {result.seconds:.1f} s -> {result.db_url}")
    for code, problem in result.failures.items():
        typer.echo(f"warning: {code} failed and was withdrawn: {problem}", err=True)
    from study.protocols import load_protocol

    conditions = list(load_protocol(result.protocol).conditions)
    figures = summarize(result.db_url, result.protocol, conditions)
    for method, m in figures.items():
        typer.echo(f"  {method}: " + ", ".join(_fmt(k, v) for k, v in m.items()))
    if summary is not None:
        typer.echo(f"wrote {write_summary(figures, summary)}")
    if not no_report:
        from analysis.report import build_report

        out = report_dir or Path("reports") / f"pilot-{result.protocol}-{seed}"
        try:
            typer.echo(f"wrote {build_report(db_url=result.db_url, out_dir=out, domains=study_domains())}")
        except ValueError as exc:
            fail(f"the pilot ran but the report failed: {exc}")
    if result.failures:
        fail(f"{len(result.failures)} of {len(result.codes)} simulated sessions failed (see the warnings above)")


def _floats(text: str, name: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        fail(f"{name} must be comma-separated numbers, got {text!r}")
    if not values:
        fail(f"{name} must list at least one number")
    return values


def pilot_sweep(
    protocol: str = typer.Option("followup", "--protocol", help="Protocol id (driving studies: followup, driving)."),
    participants: int = typer.Option(8, "--participants", help="Simulated participants per cell."),
    seed: int = typer.Option(0, "--seed", help="Master seed (the same participants in every cell)."),
    noises: str = typer.Option("0.02,0.05,0.1", "--perception-noise", help="Comma-separated perception noises."),
    rationalities: str = typer.Option("3,10,30", "--rationality", help="Comma-separated APReL rationalities."),
    out: Path = typer.Option(Path("results/pilot/sweep.csv"), "--out", help="CSV of the sweep."),
    work_dir: Optional[Path] = typer.Option(None, "--work-dir", help="Where the cells' SQLite files go (default: a temp dir)."),
    workers: int = typer.Option(1, "--workers", help="Processes per cell."),
) -> None:
    """Sweep perception noise × APReL rationality over pilots; one CSV row per (cell, method)."""
    from study.simulated.pilot import PilotError
    from study.simulated.sweep import run_sweep

    try:
        rows = run_sweep(protocol, _floats(noises, "--perception-noise"), _floats(rationalities, "--rationality"),
                         participants, seed, out, work_dir=work_dir, workers=workers, progress=typer.echo)
    except (PilotError, ValueError) as exc:
        fail(str(exc))
    typer.echo(f"wrote {out} ({len(rows)} rows)")


def register(app: typer.Typer) -> None:
    """Add the `pilot` and `pilot-sweep` commands to the main app."""
    app.command("pilot")(pilot)
    app.command("pilot-sweep")(pilot_sweep)
