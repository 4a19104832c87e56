"""The statistics report: `build_report(db_url, benchmark_dir, out_dir)` -> report.html (+ .md).

The report covers whatever it is given: the user studies from the database, the simulation
benchmark from its result CSVs, or both. Same inputs give byte-identical files (no timestamps,
sorted tables, fixed figure metadata).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path

from analysis.benchmark_codebook import codebook
from analysis.benchmark_section import PAIRWISE_FILE, benchmark_section
from analysis.document import (
    BulletList,
    Document,
    Figure,
    Heading,
    Paragraph,
    Table,
    to_html,
    to_markdown,
)
from analysis.selection import FILTER_RULES, select_sessions
from analysis.study_section import StudyDomainLike, study_section
from analysis.tables import load_tables, redact_url
from db.export import study_tables
from surveys import Instrument, load_instrument

STUDY_ORDER = ("robot", "driving", "followup")
HTML_NAME, MD_NAME, FIGURE_DIR = "report.html", "report.md", "figures"
CODEBOOK_NAME = "benchmark_codebook.csv"


def _versions() -> str:
    names = ("pingouin", "statsmodels", "scipy", "pandas", "matplotlib")
    found = []
    for name in names:
        try:
            found.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            continue
    return ", ".join(found)


def _conditions(value: object) -> list[str]:
    if isinstance(value, str):
        try:
            value = json.loads(value)
        except ValueError:
            return []
    return [str(v) for v in value] if isinstance(value, (list, tuple)) else []


def _studies_part(doc: Document, db_url: str, instrument: Instrument,
                  domains: Mapping[str, StudyDomainLike], study: str | None = None) -> None:
    tables = load_tables(db_url)
    if study is not None:  # one study's rows only (db.export.study_tables)
        tables = study_tables(tables, study)
    selection = select_sessions(tables)
    doc.add(Heading(2, "Data filter"))
    doc.add(BulletList(FILTER_RULES))
    doc.add(Table(
        ("Study", "Enrolled", "Withdrawn (excluded)", "Incomplete (excluded)", "Included",
         "of which simulated"),
        tuple((r.study_id, str(r.enrolled), str(r.withdrawn), str(r.incomplete), str(r.included),
               str(r.simulated_included)) for r in selection.counts.itertuples()),
        "Sessions per study",
    ))
    studies = tables["studies"].copy()
    studies["conditions"] = [_conditions(v) for v in studies["conditions"]]
    order = {s: k for k, s in enumerate(STUDY_ORDER)}
    studies = studies.assign(_o=[order.get(s, len(order)) for s in studies["id"]])
    studies = studies.sort_values(["_o", "id"])
    if studies.empty:
        doc.add(Paragraph("The database holds no study."))
    for _, study in studies.iterrows():
        sessions = selection.study_sessions(str(study["id"]))
        blocks = tables["blocks"]
        seen = blocks.loc[blocks["session_id"].isin(sessions["session_id"]), "method"].astype(str)
        study = study.copy()
        study["conditions"] = study["conditions"] + sorted(set(seen) - set(study["conditions"]))
        counts = selection.counts[selection.counts["study_id"].astype(str) == str(study["id"])]
        study_section(doc, study, sessions, tables, instrument, domains.get(str(study["id"])),
                      None if counts.empty else counts.iloc[0])


def build_report(
    db_url: str | None = None,
    benchmark_dir: str | Path | None = None,
    out_dir: str | Path = "reports",
    instrument_path: str | Path | None = None,
    study: str | None = None,
    domains: Mapping[str, StudyDomainLike] | None = None,
    cache_dir: str | Path | None = None,
) -> Path:
    """Write report.html (self-contained), report.md and figures/*.svg to `out_dir` (with a
    benchmark: also benchmark_pairwise.csv, the full pairwise tables, and benchmark_codebook.csv).

    `study`: only that study of the database (ValueError if it has none of that id).
    `domains`: per study id, its domain (`study.protocols.study_domains()`): the names and units
    of the style dimensions and of the task error in the labels; a study without one is reported
    without units (this package knows no study's units itself).
    `cache_dir`: the benchmark analysis cache per result file (`analysis.benchmark_cache`; None:
    $PECAN_ANALYSIS_CACHE, else none).

    Returns the HTML path. ValueError (one line) when nothing is given or an input is unusable.
    """
    if db_url is None and benchmark_dir is None:
        raise ValueError("nothing to report: give a database URL and/or a benchmark directory")
    instrument = load_instrument(instrument_path)
    doc = Document("PECAN study report")
    inputs = []
    if db_url is not None:
        inputs.append(f"database {redact_url(db_url)}" + (f", study {study}" if study else ""))
    if benchmark_dir is not None:
        inputs.append(f"benchmark results {benchmark_dir}")
    doc.add(Paragraph(f"Inputs: {'; '.join(inputs)}. Questionnaire: {instrument.path.name} "
                      f"(version {instrument.version}). Software: {_versions()}."))
    doc.add(Paragraph(
        "User studies: per measure, both a two-tailed paired t-test and a Wilcoxon signed-rank "
        "test (R's wilcox.test conventions); the primary one per measure is declared before the "
        "data (analysis/primary_tests.toml), the other is a sensitivity result; primary p-values "
        "are Holm-adjusted within each study. d_z = "
        "mean(difference) / sd(difference) with a noncentral-t 95 % CI; 'n for 80 % power' at the "
        "observed d_z and at the CI bound nearer 0 (statsmodels TTestPower). A linear mixed model "
        "(random intercept per participant; Satterthwaite df) gives the method and the period "
        "(order) effects; "
        "attempts and success are also modelled as counts and binary outcomes (Poisson GEE, "
        "negative binomial, discrete-time survival censored at the attempt cap, binomial GEE). "
        "A study with a registered analysis plan opens with its confirmatory tests as planned "
        "and the deviations from the plan; everything after them is exploratory. "
        "Benchmark: one family per result file (comparison); see its section for the tests."
    ))
    if db_url is not None:
        _studies_part(doc, db_url, instrument, domains or {}, study)
    bench = benchmark_section(doc, Path(benchmark_dir), cache_dir) if benchmark_dir is not None else None
    html = write_report(doc, Path(out_dir))
    if bench is not None:
        bench.pairwise_table().to_csv(Path(out_dir) / PAIRWISE_FILE, index=False,
                                      float_format="%.10g", lineterminator="\n")
        codebook().to_csv(Path(out_dir) / CODEBOOK_NAME, index=False, lineterminator="\n")
    return html


def write_report(doc: Document, out_dir: Path) -> Path:
    """Write the HTML, the Markdown and the figure files of `doc`; return the HTML path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    fig_dir = out_dir / FIGURE_DIR
    figures = [b for b in doc.blocks if isinstance(b, Figure)]
    if figures:
        fig_dir.mkdir(exist_ok=True)
    for fig in figures:
        (fig_dir / f"{fig.name}.svg").write_text(fig.svg, encoding="utf-8")
    (out_dir / MD_NAME).write_text(to_markdown(doc, FIGURE_DIR), encoding="utf-8")
    html_path = out_dir / HTML_NAME
    html_path.write_text(to_html(doc), encoding="utf-8")
    return html_path

