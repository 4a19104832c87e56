"""Number formatting for the report tables (missing values shown as an em dash, never 'nan')."""

from __future__ import annotations

import math

DASH = "—"
NOT_COMPUTABLE = "not computable"


def _settled(x: float) -> float:
    """`x` without its floating-point noise: the double nearest to its 12-significant-digit decimal.

    A value that is a decimal tie (0.725) but computed as 0.7250000000000001 here and as the
    double nearest 0.725 (0.72499999999999997...) by R would print 0.73 here and 0.72 in R; after
    settling both print as R's `sprintf("%.2f")` and `round()` do.
    """
    return float(f"{x:.12g}")


def num(x: float | None, digits: int = 2) -> str:
    """`x` with `digits` decimals (R's rounding of the same value; never "-0.00"), or a dash when
    missing or not finite."""
    if x is None or not math.isfinite(float(x)):
        return DASH
    text = f"{_settled(float(x)):.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text


def pval(p: float | None) -> str:
    """A p-value: '< 0.001' below one in a thousand, else three decimals."""
    if p is None or not math.isfinite(float(p)):
        return DASH
    return "< 0.001" if p < 0.001 else num(p, 3)


def mean_se(mean: float, se: float, digits: int = 2) -> str:
    """'M (SE)', e.g. '6.10 (0.87)'; the SE part is a dash with fewer than 2 values."""
    return f"{num(mean, digits)} ({num(se, digits)})"
