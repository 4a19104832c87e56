"""The PECAN canonical square: a click anywhere in it picks z ∈ [-1, 1]².

The square is a dense grid of GRID × GRID cells generated in the browser (a Vega-Lite sequence, so
the page stays small) with a point selection: a click anywhere lands in a cell and returns its
centre, a resolution of 2/GRID. No axes or labels (the space is learned); previous clicks are
drawn as numbered dots.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence

import altair as alt
import pandas as pd
import streamlit as st

GRID = 51
SELECTION = "z"


def square_chart(
    previous: Sequence[tuple[float, float]], size: int = 420, earlier: Sequence[tuple[float, float]] = ()
) -> alt.LayerChart:
    """The square with its click selection, the current target's clicks as numbered dots and the
    block's earlier targets' clicks as grey dots."""
    half = 1.0 / (GRID - 1)
    scale_x = alt.Scale(domain=[-1 - half, 1 + half], nice=False, zero=False)
    scale_y = alt.Scale(domain=[-1 - half, 1 + half], nice=False, zero=False)
    grid = (
        alt.Chart(alt.sequence(0, GRID * GRID, as_="i"))
        .transform_calculate(
            zx=f"(datum.i % {GRID}) * 2 / {GRID - 1} - 1",
            zy=f"floor(datum.i / {GRID}) * 2 / {GRID - 1} - 1",
        )
        .transform_calculate(x0=f"datum.zx - {half}", x1=f"datum.zx + {half}",
                             y0=f"datum.zy - {half}", y1=f"datum.zy + {half}")
        .mark_rect(color="#dfe7f2", stroke="#dfe7f2", strokeWidth=0.6)
        .encode(
            x=alt.X("x0:Q", scale=scale_x, axis=None), x2="x1:Q",
            y=alt.Y("y0:Q", scale=scale_y, axis=None), y2="y1:Q",
        )
        .add_params(alt.selection_point(name=SELECTION, fields=["zx", "zy"], on="click", clear=False, toggle=False))
    )
    layers: list[Any] = [grid]
    if earlier:
        old = pd.DataFrame({"zx": [p[0] for p in earlier], "zy": [p[1] for p in earlier]})
        layers.append(alt.Chart(old).mark_circle(size=50, color="#7f8c8d", opacity=0.6, clip=True).encode(
            x=alt.X("zx:Q", scale=scale_x, axis=None), y=alt.Y("zy:Q", scale=scale_y, axis=None)))
    if previous:
        dots = pd.DataFrame({"zx": [p[0] for p in previous], "zy": [p[1] for p in previous],
                             "n": [str(i + 1) for i in range(len(previous))]})
        base = alt.Chart(dots).encode(x=alt.X("zx:Q", scale=scale_x, axis=None), y=alt.Y("zy:Q", scale=scale_y, axis=None))
        layers.append(base.mark_circle(size=90, color="#c0392b", opacity=0.85, clip=True))
        layers.append(base.mark_text(dy=-12, color="#7b241c", fontSize=11, clip=True).encode(text="n:N"))
    # autosize "none": the plot is exactly size × size px whatever the dots' labels need, so the
    # cells fill the square evenly (with "fit" the labels shrank the y range and the bottom rows)
    return (alt.layer(*layers).properties(width=size, height=size, autosize=alt.AutoSizeParams(type="none"), padding=0)
            .configure_view(strokeWidth=1, stroke="#8a9bb0"))


def picked_point(event: Any) -> Optional[tuple[float, float]]:
    """The (zx, zy) of a chart selection event, or None."""
    try:
        sel = event["selection"][SELECTION]
    except (KeyError, TypeError):
        sel = getattr(getattr(event, "selection", None), SELECTION, None)
    if not sel:
        return None
    first = sel[0] if isinstance(sel, list) else sel
    try:
        return float(first["zx"]), float(first["zy"])
    except (KeyError, TypeError, ValueError):
        return None


def show_square(
    key: str, previous: Sequence[tuple[float, float]], earlier: Sequence[tuple[float, float]] = ()
) -> Optional[tuple[float, float]]:
    """Draw the square; the point clicked in this run (None if no click)."""
    event = st.altair_chart(square_chart(previous, earlier=earlier), on_select="rerun", key=key, width="content", theme=None)
    return picked_point(event)
