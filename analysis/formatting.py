"""Number formatting for the report tables (missing values shown as an em dash, never 'nan')."""

from __future__ import annotations

import math

DASH = "—"
NOT_COMPUTABLE = "not computable"


def num(x: float | None, digits: int = 2) -> str:
    """`x` with `digits` decimals, or a dash when missing or not finite."""
    if x is None or not math.isfinite(float(x)):
        return DASH
    return f"{float(x):.{digits}f}"


def pval(p: float | None) -> str:
    """A p-value: '< 0.001' below one in a thousand, else three decimals."""
    if p is None or not math.isfinite(float(p)):
        return DASH
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def mean_se(mean: float, se: float, digits: int = 2) -> str:
    """'M (SE)', e.g. '6.10 (0.87)'; the SE part is a dash with fewer than 2 values."""
    return f"{num(mean, digits)} ({num(se, digits)})"
