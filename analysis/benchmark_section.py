"""The report section of the simulation benchmark: one family per comparison (result file).

Per comparison and env: a table of M (SE) with methods as rows (in method order), a table of the
tests per metric (the primary blocked test, Friedman on the seeds, with its family's Holm p; the
paper's one-way ANOVA beside it, and whether the two agree at α), the significant pairs
summarised, and one dot-plot figure per metric.
The full pairwise tables go to `benchmark_pairwise.csv` beside the report (`PAIRWISE_FILE`).
"""

from __future__ import annotations

import math
from pathlib import Path

from analysis.benchmark import ALPHA, TEST_RULE, Benchmark, MetricResult, analyse_benchmark, axis_label
from analysis.benchmark_codebook import described
from analysis.document import BulletList, Document, Figure, Heading, Notice, Paragraph, Table
from analysis.figures import DotPanel, dot_figure, stars
from analysis.formatting import DASH, NOT_COMPUTABLE, mean_se, num, pval

PAIRWISE_FILE = "benchmark_pairwise.csv"
PRIMARY_NAME = "Friedman + Wilcoxon signed-rank by seed (Holm over the family)"


def _test_cell(t) -> str:  # noqa: ANN001 (GroupTest or Anova)
    if not t.ok:
        return f"{NOT_COMPUTABLE}: {t.message}"
    if hasattr(t, "f"):  # classic Anova
        return f"F({t.df_between}, {t.df_within}) = {num(t.f)}, p {_p(t.p)}, η² = {num(t.eta_sq, 3)}"
    if t.name == "Welch ANOVA":
        return f"F({num(t.df1, 0)}, {num(t.df2, 1)}) = {num(t.statistic)}, p {_p(t.p)}"
    if t.name.startswith("Levene"):
        return f"F({num(t.df1, 0)}, {num(t.df2, 0)}) = {num(t.statistic)}, p {_p(t.p)}"
    extra = f", {t.n} seeds" if t.name == "Friedman" else ""
    return f"χ²({num(t.df1, 0)}) = {num(t.statistic)}, p {_p(t.p)}{extra}"


def _agreement(r: MetricResult) -> str:
    """Whether the primary (Friedman, family-adjusted) and the paper's ANOVA agree at α."""
    if not (r.friedman.ok and r.anova.ok) or not math.isfinite(r.friedman_p_adj):
        return DASH
    primary, paper = r.friedman_p_adj < ALPHA, r.anova.p < ALPHA
    if primary == paper:
        return "agree (" + ("both significant" if primary else "neither significant") + ")"
    return "DISAGREE: " + ("Friedman significant, ANOVA not" if primary else "ANOVA significant, Friedman not")


def _p(p: float) -> str:
    text = pval(p)
    return text if text.startswith("<") else f"= {text}"


def _pairs_summary(r: MetricResult) -> str:
    if r.pairwise is None or r.pairwise.empty:
        return f"{r.metric}: no pairs"
    family = f"family {r.family}" if r.family != r.metric else "own family, exploratory"
    sig = r.pairwise[r.pairwise["primary_p_adj"] < ALPHA]
    if sig.empty:
        head = f"{r.metric} ({family}): no significant pair"
    else:
        parts = []
        for row in sig.itertuples(index=False):
            sign = "<" if row.mean1 < row.mean2 else ">"
            parts.append(f"{row.group1} {sign} {row.group2} ({pval(row.primary_p_adj)}, "
                         f"{row.seed_pairs} seeds)")
        head = f"{r.metric} ({family}, {len(sig)} of {len(r.pairwise)} pairs): " + "; ".join(parts)
    blocked = r.pairwise[r.pairwise["note"] != ""]
    if len(blocked):
        head += f". {len(blocked)} pair(s) without a p: " + "; ".join(
            f"{x.group1}–{x.group2} {x.note}" for x in blocked.itertuples(index=False))
    return head


def _marks(r: MetricResult) -> list[str]:
    """Asterisks per method for its primary pairwise p against the first (reference) method."""
    if r.pairwise is None or not r.descriptives:
        return []
    ref = r.descriptives[0].method
    marks = [""]
    for d in r.descriptives[1:]:
        row = r.pairwise[(r.pairwise["group1"] == ref) & (r.pairwise["group2"] == d.method)]
        p = float(row["primary_p_adj"].iloc[0]) if len(row) else math.nan  # Holm over the family
        marks.append(stars(p))
    return marks


def _env_part(doc: Document, comparison: str, env: str, results: list[MetricResult]) -> None:
    doc.add(Heading(4, f"{comparison} / {env}"))
    methods = [d.method for d in results[0].descriptives]
    rows = []
    for m in methods:
        cells, runs = [], set()
        for r in results:
            d = next((x for x in r.descriptives if x.method == m), None)
            cells.append(mean_se(d.mean, d.se, 3) if d else DASH)
            if d:
                runs.add(d.n)
        rows.append((m, ", ".join(map(str, sorted(runs))) or "0", *cells))
    doc.add(Table(("Method", "runs", *[axis_label(r.metric) for r in results]), tuple(rows),
                  f"{comparison} / {env}: mean (SE) over runs, methods in the comparison's order"))
    test_rows = tuple(
        (r.metric, r.family if r.family != r.metric else "own (exploratory)", str(r.k),
         _test_cell(r.friedman) + (f"; left out (one run): {', '.join(r.excluded)}" if r.excluded else ""),
         pval(r.friedman_p_adj), _test_cell(r.anova), _agreement(r))
        for r in results
    )
    doc.add(Table(("Metric", "family", "groups", "Primary: Friedman (blocked by seed)", "p (Holm, family)",
                   "Paper's test: one-way ANOVA", "at α = .05"), test_rows,
                  f"{comparison} / {env}: tests per metric (groups: this comparison only)"))
    doc.add(Paragraph("Significant pairs (seed-paired Wilcoxon signed-rank, p Holm-adjusted over every "
                      "pair of every metric of the family):"),
            BulletList(tuple(_pairs_summary(r) for r in results)))
    for r in results:
        ref = r.descriptives[0].method if r.descriptives else DASH
        panel = DotPanel(
            title=f"{comparison} / {env}: {r.metric}", xlabel=axis_label(r.metric),
            labels=[d.method for d in r.descriptives],
            values=[r.values.get(d.method, []) for d in r.descriptives],
            means=[d.mean for d in r.descriptives], ci=[d.ci95 for d in r.descriptives],
            marks=_marks(r),
        )
        name = f"benchmark_{comparison}_{env}_{r.metric}"
        doc.add(Figure(name, dot_figure(panel, name),
                       f"{comparison} / {env} / {r.metric}: each dot one run, diamond and bar the "
                       f"mean and its 95 % CI; asterisks after a label: {PRIMARY_NAME} "
                       f"pairwise difference from {ref} (* p < .05, ** p < .01, *** p < .001)."))


def benchmark_section(doc: Document, directory: Path, cache_dir: Path | None = None) -> Benchmark:
    """Append the benchmark section for the CSVs in `directory`; returns the analysis
    (`cache_dir`: the per-file analysis cache, see `analysis.benchmark_cache`)."""
    bench = analyse_benchmark(directory, cache_dir)
    doc.add(Heading(2, "Simulation benchmark"))
    doc.add(Paragraph(
        f"Long-format results (env, method, run, seed, metric, value; codebook: "
        f"benchmark_codebook.csv) read from {directory}: "
        + (", ".join(bench.files) if bench.files else "no usable CSV file")
        + ". Each file is its own comparison and family of tests (never pooled). "
        + TEST_RULE + f" Full pairwise tables (every test, every pair): {PAIRWISE_FILE}."
    ))
    for note in bench.notes:
        doc.add(Notice(note))
    unknown = sorted({r.metric for r in bench.results if not described(r.metric)})
    if unknown:
        doc.add(Notice(f"metric(s) not in the codebook (analysis/benchmark_codebook.py): "
                       f"{', '.join(unknown)}; analysed without a unit"))
    if not bench.results:
        doc.add(Notice("No benchmark results to analyse."))
        return bench
    for comparison in sorted({r.comparison for r in bench.results}):
        doc.add(Heading(3, f"Comparison: {comparison}"))
        part = [r for r in bench.results if r.comparison == comparison]
        for env in sorted({r.env for r in part}):
            _env_part(doc, comparison, env, [r for r in part if r.env == env])
    return bench
