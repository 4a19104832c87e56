"""Figures for the report: paired per-participant lines, means with 95 % CIs, benchmark dot plots.

`paired_figure`: one panel per measure; a thin grey line per participant joins their values under
each method, a coloured point with a 95 % CI bar shows each method's mean; labelled y axes with
units; Likert panels span 1-7; brackets with asterisks mark significant (Holm-adjusted) pairs.
`dot_figure`: one benchmark metric; methods on the y axis (so long labels never overlap), each run
a small dot, the mean with its 95 % CI.

Colours are the Okabe-Ito colour-blind-safe palette, one colour per method, never repeated within
a figure of up to 8 methods. Figures are SVG text with fixed metadata and hash salt, so the same
inputs give the same bytes. Matplotlib's object API is used (no pyplot state, no display backend).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field

# Okabe & Ito (2008): blue, vermillion, bluish green, orange, reddish purple, sky blue, black, yellow
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#E69F00", "#CC79A7", "#56B4E9", "#000000", "#F0E442")


def stars(p: float) -> str:
    """*** p < .001, ** p < .01, * p < .05, else ''."""
    if not math.isfinite(p):
        return ""
    return "***" if p < 0.001 else "**" if p < 0.01 else "*" if p < 0.05 else ""


@dataclass(frozen=True)
class PairedPanel:
    """One measure: per-participant values per method (aligned by `participants`), the means and
    their 95 % CIs, significant pairs (i, j, p) and whether the axis is a 1-7 Likert scale."""

    title: str
    ylabel: str
    labels: list[str]
    values: list[list[float]]
    participants: list[str]
    means: list[float]
    ci: list[tuple[float, float]]
    pairs: list[tuple[int, int, float]] = field(default_factory=list)
    likert: bool = False


def _svg(fig, name: str) -> str:  # noqa: ANN001 (matplotlib Figure)
    buf = io.StringIO()
    fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None})
    svg = buf.getvalue()
    return svg[svg.index("<svg"):]  # drop the XML declaration and DOCTYPE for inline use


def _draw_paired(ax, panel: PairedPanel) -> None:  # noqa: ANN001 (matplotlib Axes)
    xs = list(range(len(panel.labels)))
    for row in range(len(panel.participants)):
        ys = [panel.values[k][row] if row < len(panel.values[k]) else math.nan for k in xs]
        ax.plot(xs, ys, color="#9a9a9a", linewidth=0.8, alpha=0.7, marker="o", markersize=2.5,
                zorder=1)
    for k in xs:
        lo, hi = panel.ci[k]
        mean = panel.means[k]
        if not math.isfinite(mean):
            continue
        err = [[mean - lo], [hi - mean]] if math.isfinite(lo) and math.isfinite(hi) else None
        ax.errorbar([k + 0.12], [mean], yerr=err, fmt="o", color=PALETTE[k % len(PALETTE)],
                    markersize=7, capsize=5, linewidth=2, zorder=3)
    ax.set_xticks(xs, panel.labels)
    ax.set_xlim(-0.4, len(xs) - 0.6)
    ax.set_title(panel.title, fontsize=9, wrap=True)
    ax.set_ylabel(panel.ylabel, fontsize=8)
    finite = [v for col in panel.values for v in col if math.isfinite(v)]
    finite += [b for pair in panel.ci for b in pair if math.isfinite(b)]
    low = 1.0 if panel.likert else min(finite + [0.0])
    high = 7.0 if panel.likert else max(finite + [1e-9])
    span = (high - low) or 1.0
    level = high
    for i, j, p in panel.pairs:
        level += 0.06 * span
        ax.plot([i, i, j, j], [level, level + 0.02 * span, level + 0.02 * span, level],
                color="black", linewidth=0.8)
        ax.text((i + j) / 2, level + 0.025 * span, stars(p), ha="center", va="bottom", fontsize=10)
        level += 0.08 * span
    if panel.likert:
        ax.set_ylim(0.8, max(7.2, level + 0.05 * span))
        ax.set_yticks(range(1, 8))
    else:
        ax.set_ylim(low - 0.05 * span, level + 0.08 * span)
    ax.spines[["top", "right"]].set_visible(False)


def paired_figure(panels: list[PairedPanel], name: str) -> str:
    """An SVG with one paired-lines panel per measure, deterministic for equal inputs."""
    import matplotlib
    from matplotlib.figure import Figure

    cols = min(max(len(panels), 1), 3)
    rows = max(1, math.ceil(len(panels) / cols))
    with matplotlib.rc_context({"svg.hashsalt": f"pecan-report-{name}", "svg.fonttype": "none"}):
        fig = Figure(figsize=(3.6 * cols, 3.3 * rows), layout="constrained")
        axes = fig.subplots(rows, cols, squeeze=False)
        for k, ax in enumerate(axes.flat):
            if k < len(panels):
                _draw_paired(ax, panels[k])
            else:
                ax.set_visible(False)
        return _svg(fig, name)


@dataclass(frozen=True)
class DotPanel:
    """One benchmark metric: per-method run values, means, 95 % CIs and which pairs to mark."""

    title: str
    xlabel: str
    labels: list[str]
    values: list[list[float]]
    means: list[float]
    ci: list[tuple[float, float]]
    marks: list[str] = field(default_factory=list)  # per method, e.g. '*' vs the reference


def dot_figure(panel: DotPanel, name: str) -> str:
    """An SVG dot plot of one metric: methods top to bottom, runs as dots, mean ± 95 % CI."""
    import matplotlib
    from matplotlib.figure import Figure

    n = len(panel.labels)
    width = max(len(label) for label in panel.labels) if panel.labels else 5
    with matplotlib.rc_context({"svg.hashsalt": f"pecan-report-{name}", "svg.fonttype": "none"}):
        # Fixed margins from the longest label (8 pt: ~0.065 in per character) instead of
        # matplotlib's constrained layout, which measured every tick label again and took half of
        # the benchmark report's time (190 figures).
        fig_w, fig_h = 4.2 + 0.07 * (width + 4), 0.9 + 0.42 * n  # + room for " ***"
        fig = Figure(figsize=(fig_w, fig_h))
        fig.subplots_adjust(left=(0.2 + 0.065 * (width + 4)) / fig_w, right=1 - 0.15 / fig_w,
                            bottom=0.5 / fig_h, top=1 - 0.3 / fig_h)
        ax = fig.subplots()
        for k in range(n):
            y = n - 1 - k
            colour = PALETTE[k % len(PALETTE)]
            vals = [v for v in panel.values[k] if math.isfinite(v)]
            offsets = [((i % 5) - 2) * 0.05 for i in range(len(vals))]  # fixed, not random
            ax.scatter(vals, [y + 0.18 + o for o in offsets], s=9, color=colour, alpha=0.5,
                       linewidths=0)
            mean, (lo, hi) = panel.means[k], panel.ci[k]
            if math.isfinite(mean):
                err = [[mean - lo], [hi - mean]] if math.isfinite(lo) and math.isfinite(hi) else None
                ax.errorbar([mean], [y - 0.12], xerr=err, fmt="D", color=colour, markersize=5,
                            capsize=3, linewidth=1.5)
        labels = [f"{lab} {panel.marks[k]}".rstrip() if k < len(panel.marks) else lab
                  for k, lab in enumerate(panel.labels)]
        ax.set_yticks(range(n - 1, -1, -1), labels, fontsize=8)
        ax.set_ylim(-0.6, n - 0.4)
        ax.set_xlabel(panel.xlabel, fontsize=8)
        ax.set_title(panel.title, fontsize=9)
        ax.grid(axis="x", color="#dddddd", linewidth=0.6)
        ax.set_axisbelow(True)
        ax.spines[["top", "right"]].set_visible(False)
        return _svg(fig, name)
