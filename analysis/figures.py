"""Figures like the paper's: bars of means with standard-error bars, asterisks on significant pairs.

Figures are returned as SVG text with fixed metadata and hash salt, so the same inputs give the
same bytes. Matplotlib's object API is used (no pyplot state, no display backend).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field

PALETTE = ("#4C72B0", "#DD8452", "#55A868", "#C44E52", "#8172B3", "#937860", "#DA8BC3", "#8C8C8C")


@dataclass(frozen=True)
class Panel:
    """One subplot: a bar per method; `pairs` are (i, j, p) of significant comparisons."""

    title: str
    labels: list[str]
    means: list[float]
    ses: list[float]
    pairs: list[tuple[int, int, float]] = field(default_factory=list)


def stars(p: float) -> str:
    """*** p < .001, ** p < .01, * p < .05, else ''."""
    if not math.isfinite(p):
        return ""
    return "***" if p < 0.001 else "**" if p < 0.01 else "*" if p < 0.05 else ""


def _finite(x: float) -> float:
    return x if math.isfinite(x) else 0.0


def _draw(ax, panel: Panel) -> None:  # noqa: ANN001 (matplotlib Axes)
    xs = list(range(len(panel.labels)))
    means = [_finite(m) for m in panel.means]
    ses = [_finite(s) for s in panel.ses]
    colors = [PALETTE[i % len(PALETTE)] for i in xs]
    ax.bar(xs, means, yerr=ses, capsize=4, color=colors, edgecolor="black", linewidth=0.6)
    crowded = len(xs) > 3
    ax.set_xticks(xs, panel.labels, rotation=30 if crowded else 0, ha="right" if crowded else "center")
    ax.set_title(panel.title, fontsize=10)
    tops = [m + s for m, s in zip(means, ses)]
    height = max([abs(t) for t in tops] + [1e-9])
    level = max(tops + [0.0])
    for i, j, p in panel.pairs:
        level += 0.08 * height
        tip = level + 0.02 * height
        ax.plot([i, i, j, j], [level, tip, tip, level], color="black", linewidth=0.8)
        ax.text((i + j) / 2, tip + 0.005 * height, stars(p), ha="center", va="bottom", fontsize=11)
        level += 0.06 * height
    ax.set_ylim(top=max(level + 0.05 * height, ax.get_ylim()[1]))
    ax.spines[["top", "right"]].set_visible(False)


def bar_figure(panels: list[Panel], name: str, caption_hint: str = "") -> str:
    """An SVG (text) with one bar panel per entry of `panels`, deterministic for equal inputs."""
    import matplotlib
    from matplotlib.figure import Figure

    cols = min(len(panels), 3)
    rows = math.ceil(len(panels) / cols)
    with matplotlib.rc_context({"svg.hashsalt": f"pecan-report-{name}", "svg.fonttype": "none"}):
        fig = Figure(figsize=(3.4 * cols, 3.0 * rows), layout="constrained")
        axes = fig.subplots(rows, cols, squeeze=False)
        for k, ax in enumerate(axes.flat):
            if k < len(panels):
                _draw(ax, panels[k])
            else:
                ax.set_visible(False)
        if caption_hint:
            fig.suptitle(caption_hint, fontsize=9)
        buf = io.StringIO()
        fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None})
    svg = buf.getvalue()
    return svg[svg.index("<svg"):]  # drop the XML declaration and DOCTYPE for inline use
