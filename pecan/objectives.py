"""Training terms beyond the paper's two losses, aimed at the decoded space a participant clicks.

- **Within-task reconstruction scale** (`PecanConfig.recon_scale="cluster"`): the reconstruction
  error of a demonstration is measured, per resampled step and state dimension, in units of its
  own task group's spread at that step (k-means groups without task labels, `pecan.clusters`),
  floored at `recon_floor` times the group's largest per-step spread of that dimension (of all its
  dimensions when the group moves this one by less than `STILL_FRACTION` of that). With the
  pooled scale a 2 m error in the last highway position is 0.01 standard deviations (the
  dimension's spread there is dominated by the ~225 m task offset), so the decoder need not get
  the gap right; measured in the task's own spread (1.9 m there) it must.
- **Latent interpolation** (`interp_weight > 0`, in `pecan.training`): for pairs of demos of
  one task group, the decoder at a mix (1 − λ) z_i + λ z_j of their codes must give the same mix
  of their trajectories. Between demonstrations the decoder then blends what it was shown
  instead of extrapolating freely (the paper's decoder, trained only at the demos' codes, sent
  clicks between them to collisions and to 123 km/h).
"""

from __future__ import annotations

import numpy as np

# A state dimension whose largest spread within a task group is below this fraction of the group's
# largest spread of any dimension counts as one the group does not move: its floor comes from the
# group's largest spread, as a constant dimension's does. Without it a dimension that moves by a
# hair (a platforms gripper finger at 0.1-2 % of its group's largest spread) got weights up to
# 1e6 times an arm joint's, and the decoder reproduced the hair instead of the joints
# (docs/platforms.md). The smallest moving dimensions of the other environments' PECAN training
# sets lie at >= 7 % (robot-arm, the robot study) or move with the group's largest (driving,
# polynomials), so the rule leaves their weights as they were (robot-arm's Ours-X sets, with
# intermediate styles labelled, have dimensions at 3-5 % and change; docs/pecan.md).
STILL_FRACTION = 0.05


def reconstruction_weights(
    features: np.ndarray, groups: np.ndarray, state_dim: int, floor_fraction: float
) -> np.ndarray:
    """(N, F) weights 1 / scale² for the reconstruction error of each demo's features (codec order:
    step-major, `state_dim` per step). scale = the feature's standard deviation within the demo's
    group, floored at `floor_fraction` × the group's largest per-step std of the same state
    dimension, or of all dimensions when the group moves this one by less than `STILL_FRACTION`
    of that (e.g. the highway's y, never moved, or a gripper finger moved by a hair), so every
    weight is below 1 / (floor_fraction · STILL_FRACTION · s)² for the group's largest spread s
    (before the normalisation to a mean weight of 1)."""
    feats = np.asarray(features, dtype=np.float64)
    n, f = feats.shape
    steps = f // state_dim
    g = np.asarray(groups)
    weights = np.empty_like(feats)
    for k in np.unique(g):
        rows = g == k
        std = (feats[rows].std(axis=0) if rows.sum() > 1 else np.ones(f)).reshape(steps, state_dim)
        overall = max(float(std.max()), 1e-6)
        per_dim = std.max(axis=0)
        floor = floor_fraction * np.where(per_dim >= STILL_FRACTION * overall, per_dim, overall)
        weights[rows] = (1.0 / np.maximum(std, np.maximum(floor, 1e-6)) ** 2).reshape(-1)
    return weights / weights.mean()
