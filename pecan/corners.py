"""Declared label corners: which corner of the style cube each extreme label class stands for.

PECAN's labels are classes of extreme demonstrations (SPEC §2). Which class is which corner is
data a data set declares (`label_corners`, shape (m, d), entries ±1), not something read from
the class numbering. With corners declared the classifier may start at them
(`PecanConfig.classifier_init="corners"`); training is then independent of how the classes are
numbered, bit for bit: classes are renumbered internally into the corners' canonical order
(the order of `itertools.product([-1, 1], repeat=d)`), and the classifier's rows are put back
into the caller's numbering after training.
"""

from __future__ import annotations

import numpy as np


def check_label_corners(corners: object, n_classes: int, style_dim: int) -> np.ndarray:
    """Validate declared corners: (n_classes, style_dim), entries ±1, one class per corner.

    Raises ValueError naming the offending classes.
    """
    arr = np.asarray(corners, dtype=np.float64)
    if arr.ndim != 2 or arr.shape != (n_classes, style_dim):
        raise ValueError(
            f"label_corners must have shape (n_classes={n_classes}, style_dim={style_dim}); got {arr.shape}"
        )
    bad = [c for c in range(n_classes) if not np.all(np.isin(arr[c], (-1.0, 1.0)))]
    if bad:
        raise ValueError(f"label_corners entries must be -1 or +1; classes {bad} have {arr[bad].tolist()}")
    seen: dict[tuple[float, ...], int] = {}
    for c in range(n_classes):
        key = tuple(arr[c])
        if key in seen:
            raise ValueError(f"label classes {seen[key]} and {c} are declared at the same corner {list(key)}")
        seen[key] = c
    return arr


def corner_index(corner: np.ndarray) -> int:
    """Position of a ±1 corner in itertools.product([-1, 1], repeat=d) order."""
    bits = (np.asarray(corner) > 0).astype(int)
    return int(sum(b << (len(bits) - 1 - i) for i, b in enumerate(bits)))


def canonical_order(corners: np.ndarray) -> np.ndarray:
    """(m,) the caller's class ids sorted by their corner's canonical position: entry j is the
    class trained as class j."""
    return np.argsort([corner_index(c) for c in corners], kind="stable")
