"""The report section of the simulation benchmark: ANOVA and Tukey HSD per env and metric."""

from __future__ import annotations

from pathlib import Path

from analysis.benchmark import Benchmark, MetricResult, analyse_benchmark
from analysis.document import Document, Figure, Heading, Notice, Paragraph, Table
from analysis.figures import Panel, bar_figure
from analysis.formatting import DASH, mean_se, num, pval


def _anova_text(r: MetricResult) -> tuple[str, str, str]:
    a = r.anova
    if not a.ok:
        return (f"not computed: {a.message}", DASH, DASH)
    return (f"F({a.df_between}, {a.df_within}) = {num(a.f)}", pval(a.p), num(a.eta_sq, 3))


def _reference_pairs(r: MetricResult) -> list[tuple[int, int, float]]:
    """Significant Tukey pairs that involve the first (reference) method, as bar indices."""
    if r.tukey is None or not r.descriptives:
        return []
    index = {d.method: k for k, d in enumerate(r.descriptives)}
    ref = r.descriptives[0].method
    pairs = []
    for row in r.tukey.itertuples(index=False):
        if ref in (row.group1, row.group2) and row.p_adj < 0.05:
            pairs.append((index[row.group1], index[row.group2], float(row.p_adj)))
    return sorted(pairs, key=lambda p: abs(p[1] - p[0]))


def _env_part(doc: Document, env: str, results: list[MetricResult]) -> None:
    doc.add(Heading(3, f"Environment: {env}"))
    rows = []
    for r in results:
        n = ", ".join(f"{d.method}: {d.n}" for d in r.descriptives)
        cells = "; ".join(f"{d.method} {mean_se(d.mean, d.se, 3)}" for d in r.descriptives)
        rows.append((r.metric, cells, n, *_anova_text(r)))
    doc.add(Table(("Metric", "M (SE) per method", "runs", "ANOVA", "p", "eta²"), tuple(rows),
                  f"{env}: one-way ANOVA across methods per metric"))
    for r in results:
        if r.tukey is None:
            doc.add(Notice(f"{env} / {r.metric}: {r.tukey_message}"))
            continue
        doc.add(Table(
            ("group1", "group2", "diff (group2 − group1)", "95 % CI", "p adj"),
            tuple(
                (row.group1, row.group2, num(row.diff, 4),
                 f"[{num(row.ci_low, 4)}, {num(row.ci_high, 4)}]", pval(row.p_adj))
                for row in r.tukey.itertuples(index=False)
            ),
            f"{env} / {r.metric}: Tukey HSD (family-wise 95 %)",
        ))
    panels = [
        Panel(r.metric, [d.method for d in r.descriptives], [d.mean for d in r.descriptives],
              [d.se for d in r.descriptives], _reference_pairs(r))
        for r in results
    ]
    ref = results[0].descriptives[0].method if results and results[0].descriptives else DASH
    name = f"benchmark_{env}"
    doc.add(Figure(name, bar_figure(panels, name),
                   f"{env}: mean ± SE over runs; asterisks mark Tukey-significant differences from "
                   f"{ref} (* p < .05, ** p < .01, *** p < .001)."))


def benchmark_section(doc: Document, directory: Path) -> Benchmark:
    """Append the benchmark section for the CSVs in `directory`; returns the analysis."""
    bench = analyse_benchmark(directory)
    doc.add(Heading(2, "Simulation benchmark"))
    doc.add(Paragraph(
        f"Long-format results (env, method, run, seed, metric, value) read from {directory}: "
        + (", ".join(bench.files) if bench.files else "no usable CSV file") + "."
    ))
    for note in bench.notes:
        doc.add(Notice(note))
    if not bench.results:
        doc.add(Notice("No benchmark results to analyse."))
        return bench
    for env in sorted({r.env for r in bench.results}):
        _env_part(doc, env, [r for r in bench.results if r.env == env])
    return bench
