"""The PECAN ablations of SPEC §2, under the names the benchmark uses.

- Ours-L (`train_ours_l`): the same model and schedule without labels: only the reconstruction
  loss (cfg.use_labels is forced to False; the labels argument is ignored).
- Ours-X (`train_ours_x`): the same model and losses as PECAN, trained with labels on
  *intermediate* styles instead of the extremes. The caller passes those labels (e.g.
  `select_training_set(..., label_mode="intermediate")`); this is `train_pecan` under another name.
"""

from __future__ import annotations

from .config import PecanConfig
from .model import PecanModel
from .training import ProgressFn, train_pecan


def train_ours_l(
    trajectories: object,
    labels_ignored: object,
    cfg: PecanConfig,
    seed: int = 0,
    progress: ProgressFn | None = None,
) -> PecanModel:
    """PECAN without the cross-entropy loss (labels ignored)."""
    return train_pecan(trajectories, None, cfg.replace(use_labels=False), seed, progress, method="ours-l")


def train_ours_x(
    trajectories: object,
    intermediate_labels: object,
    cfg: PecanConfig,
    seed: int = 0,
    progress: ProgressFn | None = None,
) -> PecanModel:
    """PECAN trained with labels on intermediate styles (the caller chooses them). Intermediate
    classes sit at no corner of the cube, so no corners are declared: the classifier starts at
    random, as in the paper."""
    return train_pecan(trajectories, intermediate_labels, cfg, seed, progress, method="ours-x")
