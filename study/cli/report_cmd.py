"""`pecan-study report`: regenerate the statistics report from the database and benchmark results."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from study.cli.common import fail, url_or_deprecated_db
from study.protocols import study_domains

DEFAULT_BENCHMARK_DIR = Path("results")


def report(
    url: Optional[str] = typer.Option(
        None, "--url", help="Database URL, e.g. sqlite:///data/study.sqlite (the user studies).", show_default=False,
    ),
    benchmark: Optional[Path] = typer.Option(
        None, "--benchmark", help="Folder of benchmark result CSVs (env, method, run, seed, metric, value)."
    ),
    out: Path = typer.Option(Path("reports"), "--out", help="Folder for report.html, report.md, figures/."),
    instrument: Optional[Path] = typer.Option(
        None, "--instrument", help="Questionnaire file (default: surveys/instrument.yaml)."
    ),
    db: Optional[str] = typer.Option(None, "--db", hidden=True, help="Deprecated alias of --url."),
    study: Optional[str] = typer.Option(
        None, "--study", help="Report only this study of the database (e.g. driving); default: every study.",
        show_default=False,
    ),
) -> None:
    """Write a self-contained HTML report (and Markdown) of the studies and/or the benchmark.

    The report covers what it is given. With neither --url nor --benchmark it uses the default
    database (PECAN_STUDY_DB_URL, else data/study.sqlite) and ./results, where they exist.
    --study limits the user-study part to one study.
    """
    db = url_or_deprecated_db(url, db)
    from analysis.report import build_report  # heavy (pandas, pingouin, matplotlib): import late

    if db is None and benchmark is None:
        from db.session import default_url, sqlite_path

        url = default_url()
        path = sqlite_path(url)
        db = url if path is None or path.is_file() else None
        benchmark = DEFAULT_BENCHMARK_DIR if DEFAULT_BENCHMARK_DIR.is_dir() else None
        if db is None and benchmark is None:
            fail(f"nothing to report: no database at {path} and no {DEFAULT_BENCHMARK_DIR}/ folder; "
                 "pass --url URL and/or --benchmark DIR")
    try:
        html = build_report(db_url=db, benchmark_dir=benchmark, out_dir=out, instrument_path=instrument, study=study,
                            domains=study_domains())
    except ValueError as exc:
        fail(str(exc))
    except OSError as exc:
        fail(f"cannot write the report to {out}: {exc.strerror or exc}")
    typer.echo(f"wrote {html} and {html.with_suffix('.md')}")


def register(app: typer.Typer) -> None:
    """Add the `report` command to the main app."""
    app.command("report")(report)
