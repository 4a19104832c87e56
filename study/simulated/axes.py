"""Normalised style units: each style dimension divided by the width of its range.

Driving: (speed − 40) / 60 km/h and (gap − 10) / 20 ft; robot: (distance − min) / (max − min) cm
of the task's range. The participant models perceive, compare and aim in these units.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class StyleAxes:
    """Lower ends and widths of the style ranges (style units: km/h, ft or cm)."""

    lo: tuple[float, ...]
    width: tuple[float, ...]

    @classmethod
    def from_ranges(cls, ranges: Sequence[tuple[float, float]]) -> "StyleAxes":
        """From (min, max) per dimension; ValueError on an empty or inverted range."""
        for a, b in ranges:
            if not b > a:
                raise ValueError(f"style range ({a}, {b}) must have max > min")
        return cls(tuple(float(a) for a, _ in ranges), tuple(float(b - a) for a, b in ranges))

    def norm(self, style: Sequence[float]) -> np.ndarray:
        """Style (style units) → normalised units."""
        return (np.asarray(style, dtype=np.float64) - np.asarray(self.lo)) / np.asarray(self.width)

    def scale(self, amount: Sequence[float]) -> np.ndarray:
        """A distance or tolerance (style units) → normalised units."""
        return np.asarray(amount, dtype=np.float64) / np.asarray(self.width)
