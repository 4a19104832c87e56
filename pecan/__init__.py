"""PECAN: a learned canonical space of styles shared across tasks, its ablations and baselines.

Arrays in, arrays out: nothing here knows about simulators, the app or the database.

    from pecan import PecanConfig, train_pecan, PecanModel
    model = train_pecan(trajectories, labels, PecanConfig(n_tasks=2, style_dim=2), seed=0)
"""

from .checkpoint import CheckpointError
from .config import PecanConfig
from .model import PecanModel
from .training import train_pecan

__all__ = ["CheckpointError", "PecanConfig", "PecanModel", "train_pecan"]
