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
    cache_dir: Optional[Path] = typer.Option(
        None, "--cache-dir", help="Cache of the benchmark analysis per result file, by content hash "
        "(default: $PECAN_ANALYSIS_CACHE, else ~/.cache/pecan-study/analysis).", show_default=False,
    ),
    no_cache: bool = typer.Option(False, "--no-cache", help="Analyse every result file afresh, write no cache."),
) -> None:
    """Write a self-contained HTML report (and Markdown) of the studies and/or the benchmark.

    The report covers what it is given. With neither --url nor --benchmark it uses the default
    database (PECAN_STUDY_DB_URL, else data/study.sqlite) and ./results, where they exist.
    --study limits the user-study part to one study. The benchmark's analysis of each result
    file is cached by the file's content and the analysis code (safe to delete at any time).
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
    cache = None if no_cache else (cache_dir or _default_cache_dir())
    try:
        html = build_report(db_url=db, benchmark_dir=benchmark, out_dir=out, instrument_path=instrument, study=study,
                            domains=study_domains(), cache_dir=cache)
    except ValueError as exc:
        fail(str(exc))
    except OSError as exc:
        fail(f"cannot write the report to {out}: {exc.strerror or exc}")
    typer.echo(f"wrote {html} and {html.with_suffix('.md')}")


def _default_cache_dir() -> Path:
    """$PECAN_ANALYSIS_CACHE, else $XDG_CACHE_HOME (default ~/.cache)/pecan-study/analysis."""
    import os

    env = os.environ.get("PECAN_ANALYSIS_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "pecan-study" / "analysis"


def register(app: typer.Typer) -> None:
    """Add the `report` command to the main app."""
    app.command("report")(report)
