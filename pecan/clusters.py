"""`ClusterStandardizer`: the style encoder's view of a trajectory, standardised within its cluster.

Why: tasks can differ by far more than styles do. In the driving data the highway gap moves a
few late positions by at most 6 m, while the per-step spread pooled over both tasks is ~225 m
(one task drives along x, the other along y). Standardised with pooled statistics the highway
gap is ~0.03 standard deviations: the style encoder cannot tell it from the speed's nonlinear
traces, and intermediate highway gaps land anywhere between the labelled corners.

What: k-means (k = the number of tasks, no task labels) on the training set's codec features,
measured in state units (`space="states"`: each feature times the codec's std), groups the
demonstrations. In the standardised features themselves every step and dimension has unit
spread, so the many steps where a style moves a few joints can outweigh the task: robot-arm's
k-means groups were its tasks in 3 of 20 training sets that way, and are in all 20 in state units
(docs/pecan.md, "Task groups"). The style encoder sees a trajectory minus the mean trajectory of
its nearest group (nearest in the same units), divided per state dimension by that group's
root-mean-square deviation from its mean trajectory (over the group's trajectories and steps). Whatever a task's offset, the
variation *within* it (the style) is then on a unit scale. One scale per dimension rather than
per step keeps steps where a task's demonstrations barely differ (the shared start) from being
blown up to the same weight as the steps where the style shows. A group's scale is floored at
1 % of its dimension's RMS deviation within all groups (and at 1e-4 of the dimension's RMS
deviation over everything), so a dimension a group never moves (the highway's y) stays ~0
instead of turning noise into signal; and a dimension the group moves by less than
`STILL_FRACTION` (5 %) of its largest RMS deviation, rel of it (feature units), comes out with
an RMS of at most rel / STILL_FRACTION instead of 1 (a platforms gripper moved by a hair,
docs/pecan.md, "Still dimensions").

A task can also reverse a style's direction (polynomial y = -p(x): the same style deviates by +d
in one task and -d in the other). One style encoder shared by the tasks would then have to map
opposite inputs to one code; `ClusterStandardizer.aligned` (`style_normalization="aligned"`, the
default) negates such a group's standardised features, the sign chosen by the labelled styles
(whichever of the two makes their class means point the same way as in the first group).

The task encoder and the decoder keep the codec's pooled features, so the losses and the decoded
trajectories are PECAN's own; only the style encoder's input changes
(`PecanConfig.style_normalization`).
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.cluster.vq import kmeans2

from .config import GROUP_SPACES
from .objectives import STILL_FRACTION

_FLOOR_FRACTION = 0.01
_ABS_FLOOR_FRACTION = 1e-4
_N_INIT = 10
_MIN_MEMBERS = 2


@dataclass(frozen=True)
class ClusterStandardizer:
    """Nearest-centroid groups in feature space, each with its own mean trajectory and scale.

    centroids (the groups' mean trajectories) and scale (the divisors): (k, F) arrays in the
    codec's feature space (F = seq_len * state_dim). metric: (F,) factors that turn a feature
    difference into the units distances to the centroids are measured in (`assign`): the codec's
    std, i.e. state units (`space="states"`), or None, feature units (`space="features"`, and
    checkpoints written before the field existed).
    """

    centroids: np.ndarray
    scale: np.ndarray
    metric: np.ndarray | None = None
    signs: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("centroids", "scale"):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.ndim != 2 or arr.shape != np.shape(self.centroids):
                raise ValueError(f"cluster {name} has shape {arr.shape}, expected {np.shape(self.centroids)}")
            object.__setattr__(self, name, arr)
        if not (np.all(np.isfinite(self.centroids)) and np.all(self.scale > 0)):
            raise ValueError("cluster statistics must be finite with scale > 0")
        if self.metric is not None:
            metric = np.asarray(self.metric, dtype=np.float64)
            if metric.shape != (self.centroids.shape[1],) or not np.all(np.isfinite(metric) & (metric > 0)):
                raise ValueError(f"cluster metric must be {self.centroids.shape[1]} finite values > 0; "
                                 f"got shape {metric.shape}")
            object.__setattr__(self, "metric", metric)
        if self.signs is not None:
            signs = np.asarray(self.signs, dtype=np.float64)
            if signs.shape != (self.centroids.shape[0],) or not np.all(np.abs(signs) == 1):
                raise ValueError(f"cluster signs must be {self.centroids.shape[0]} values of +1 or -1; got {signs}")
            object.__setattr__(self, "signs", signs)

    @property
    def n_clusters(self) -> int:
        return int(self.centroids.shape[0])

    @classmethod
    def fit(
        cls, features: np.ndarray, n_clusters: int, feature_scale: np.ndarray, seed: int,
        groups: np.ndarray | None = None, space: str = "states",
    ) -> "ClusterStandardizer":
        """Cluster (N, F) training features into `n_clusters` groups and fit each group's statistics.

        feature_scale: the codec's (L, D) std, which turns features back into state units (the
        scales are per state dimension, see the module docstring). seed: draws the k-means++
        initialisations (10 of them; the one with the lowest within-cluster sum of squares is
        kept). When a group would hold fewer than 2 trajectories, or there are fewer than
        2 * n_clusters trajectories, all trajectories form one group and a warning says so.
        groups: the (N,) known group of every trajectory (`check_groups`), used instead of
        k-means (no seed drawn): e.g. the task each demonstration was recorded in (the robot
        study passes them, docs/robot.md), when the tasks lie closer together than their styles
        spread.
        space: where k-means runs and `assign` measures distances. "states": the features times
        the codec's std, back in state units (rad, m, ...), where a task's offset is as large as it
        is physically; "features": the codec's standardised features, where every step and
        dimension has unit spread, so the steps where the styles show can outweigh the task
        (robot-arm: groups by style in 17 of 20 training sets; docs/pecan.md, "Task groups").
        """
        if space not in GROUP_SPACES:
            raise ValueError(f"space must be one of {GROUP_SPACES}; got {space!r}")
        feats = np.asarray(features, dtype=np.float64)
        metric = None
        if space == "states":
            metric = np.asarray(feature_scale, dtype=np.float64).reshape(-1)
            if metric.size != feats.shape[1]:
                raise ValueError(f"feature_scale has {metric.size} entries; the features have {feats.shape[1]}")
        k = int(n_clusters)
        labels = np.zeros(len(feats), dtype=int)
        if groups is not None:
            labels = check_groups(groups, len(feats), k)
        elif k > 1 and len(feats) >= _MIN_MEMBERS * k:
            found = _best_kmeans(feats if metric is None else feats * metric, k, np.random.default_rng(seed))
            if found is None:
                warnings.warn(
                    f"k-means found no {k} groups of >= {_MIN_MEMBERS} trajectories; the style "
                    "encoder's input is standardised as one group",
                    stacklevel=3,
                )
            else:
                labels = found
        elif k > 1 and len(feats) >= k:  # fewer than k: the trainer already warns
            warnings.warn(
                f"{len(feats)} trajectories are too few to find {k} task groups; the style "
                "encoder's input is standardised as one group",
                stacklevel=3,
            )
        groups = range(labels.max() + 1)
        centroids = np.stack([feats[labels == g].mean(axis=0) for g in groups])
        scale = _group_scales(feats, labels, centroids, feature_scale)
        return cls(centroids=centroids, scale=scale, metric=metric)

    def assign(self, features: np.ndarray) -> np.ndarray:
        """(N, F) features -> (N,) index of the nearest centroid (Euclidean, in `metric`'s units)."""
        feats = np.asarray(features, dtype=np.float64)
        diff = feats[:, None, :] - self.centroids[None, :, :]
        if self.metric is not None:
            diff = diff * self.metric
        return (diff**2).sum(axis=2).argmin(axis=1)

    def transform(self, features: np.ndarray, groups: np.ndarray | None = None) -> np.ndarray:
        """(N, F) features -> (N, F) float32: each row minus its cluster's mean, divided by its
        scale; the cluster is the nearest centroid, or `groups[i]` (known groups, in training)."""
        feats = np.asarray(features, dtype=np.float64)
        if feats.ndim != 2 or feats.shape[1] != self.centroids.shape[1]:
            raise ValueError(f"features must have shape (N, {self.centroids.shape[1]}); got {feats.shape}")
        group = self.assign(feats) if groups is None else np.asarray(groups, dtype=int)
        out = (feats - self.centroids[group]) / self.scale[group]
        if self.signs is not None:
            out = out * self.signs[group][:, None]
        return out.astype(np.float32)

    def aligned(self, features: np.ndarray, groups: np.ndarray, labels: np.ndarray) -> "ClusterStandardizer":
        """This standardizer with each group's sign chosen so the labelled styles point the same
        way in every group: a group whose labelled class means (`transform`, per class) have a
        negative mean cosine with the first group's is negated (a task that reverses the style's
        direction, e.g. polynomial y = -p(x)). The sign is the better of the two by that cosine,
        so no threshold is involved; groups sharing no class with the first keep +1."""
        base = dataclasses.replace(self, signs=None)
        x = base.transform(features, groups).astype(np.float64)
        g, y = np.asarray(groups, dtype=int), np.asarray(labels)
        signs = np.ones(self.n_clusters)
        for k in range(1, self.n_clusters):
            cosines = []
            for c in np.unique(y[y >= 0]):
                here, first = (y == c) & (g == k), (y == c) & (g == 0)
                if here.any() and first.any():
                    a, b = x[here].mean(axis=0), x[first].mean(axis=0)
                    norm = float(np.linalg.norm(a) * np.linalg.norm(b))
                    if norm > 0:
                        cosines.append(float(a @ b) / norm)
            if cosines and np.mean(cosines) < 0:
                signs[k] = -1.0
        return dataclasses.replace(self, signs=signs)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"centroids": self.centroids.tolist(), "scale": self.scale.tolist()}
        if self.metric is not None:
            out["metric"] = self.metric.tolist()
        if self.signs is not None:
            out["signs"] = self.signs.tolist()
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "ClusterStandardizer":
        """Inverse of `to_dict`; a dict without "metric" (written before it existed) measures in
        feature units, as its model was trained."""
        metric = data.get("metric")
        return cls(
            centroids=np.asarray(data["centroids"], dtype=np.float64),
            scale=np.asarray(data["scale"], dtype=np.float64),
            metric=None if metric is None else np.asarray(metric, dtype=np.float64),
            signs=None if data.get("signs") is None else np.asarray(data["signs"], dtype=np.float64),
        )


def check_groups(groups: object, n: int, n_clusters: int) -> np.ndarray:
    """Known groups as (n,) ints numbered 0.. by first appearance; ValueError when they are not n
    integers or not exactly `n_clusters` distinct groups (the groups missing or in excess named)."""
    arr = np.asarray(groups)
    if arr.shape != (n,) or not (np.issubdtype(arr.dtype, np.integer) or arr.dtype == bool):
        raise ValueError(f"groups must be {n} integers (one per trajectory); got shape {arr.shape}, dtype {arr.dtype}")
    values, first = np.unique(arr, return_index=True)
    if len(values) != n_clusters:
        raise ValueError(
            f"groups must hold exactly {n_clusters} distinct groups (one per task); got {len(values)}: "
            f"{values.tolist()}"
        )
    by_appearance = values[np.argsort(first)]
    relabel = {int(v): i for i, v in enumerate(by_appearance)}
    return np.array([relabel[int(v)] for v in arr], dtype=int)


def _best_kmeans(feats: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray | None:
    """Labels of the k-means++ run (of `_N_INIT`) with the lowest inertia whose groups all hold at
    least `_MIN_MEMBERS` trajectories; None when no run qualifies."""
    best, best_inertia = None, np.inf
    for _ in range(_N_INIT):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # scipy warns about empty clusters; they are rejected below
            centroids, labels = kmeans2(feats, k, iter=50, minit="++", rng=rng)
        counts = np.bincount(labels, minlength=k)
        if counts.min() < _MIN_MEMBERS:
            continue
        inertia = float(((feats - centroids[labels]) ** 2).sum())
        if inertia < best_inertia - 1e-9:
            best, best_inertia = labels, inertia
    if best is None:
        return None
    # Number the groups by their first member so the labelling does not depend on the init.
    order = np.unique(best, return_index=True)[1]
    relabel = np.empty(k, dtype=int)
    relabel[best[np.sort(order)]] = np.arange(k)
    return relabel[best]


def _group_scales(
    feats: np.ndarray, labels: np.ndarray, centroids: np.ndarray, feature_scale: np.ndarray
) -> np.ndarray:
    """(k, F) divisor per group and feature: the group's RMS deviation from its mean trajectory
    per state dimension (in state units, floored as the module docstring says), in feature units."""
    codec_scale = np.asarray(feature_scale, dtype=np.float64)
    if codec_scale.size != feats.shape[1]:
        raise ValueError(f"feature_scale has {codec_scale.size} entries; the features have {feats.shape[1]}")
    steps, dims = codec_scale.shape

    def rms_per_dim(deviations: np.ndarray) -> np.ndarray:
        in_state_units = deviations.reshape(-1, steps, dims) * codec_scale
        return np.sqrt(np.mean(in_state_units**2, axis=(0, 1)))

    within = np.concatenate([feats[labels == g] - centroid for g, centroid in enumerate(centroids)])
    floor = np.maximum.reduce([
        _FLOOR_FRACTION * rms_per_dim(within),
        _ABS_FLOOR_FRACTION * rms_per_dim(feats - feats.mean(axis=0)),
        np.full(dims, 1e-8),
    ])
    rows = []
    for g, centroid in enumerate(centroids):
        rms = np.maximum(rms_per_dim(feats[labels == g] - centroid), floor)
        rows.append((rms[None, :] / codec_scale).reshape(-1))
    return _damp_barely_moving(np.stack(rows), feats, labels, centroids, steps, dims)


def _damp_barely_moving(
    scale: np.ndarray, feats: np.ndarray, labels: np.ndarray, centroids: np.ndarray, steps: int, dims: int
) -> np.ndarray:
    """Raise the divisors of the dimensions a group barely moves, so that none is blown up.

    rel = a dimension's RMS deviation within the group (feature units) over the group's largest.
    A dimension with rel < `STILL_FRACTION` comes out of the standardisation with an RMS of at
    most rel / STILL_FRACTION instead of ~1: a platforms Kuka's gripper joints, moved by a hair
    (0.1-2 % of its arm's spread), reached the style encoder at the same unit scale as its arm
    joints. Dimensions with rel >= STILL_FRACTION keep their divisors bit for bit: every moving
    dimension of the driving, polynomial and robot-arm PECAN training sets and the study sets
    (robot-arm's Ours-X sets excepted; docs/pecan.md, "Still dimensions")."""
    out = scale.copy()
    for g, centroid in enumerate(centroids):
        dev = (feats[labels == g] - centroid).reshape(-1, steps, dims)
        rms = np.sqrt((dev**2).mean(axis=(0, 1)))
        rel = rms / max(rms.max(), 1e-12)
        divisors = scale[g].reshape(steps, dims)
        standardised_rms = np.sqrt(((dev / divisors) ** 2).mean(axis=(0, 1)))
        cap = rel / STILL_FRACTION
        # an unmoved dimension (rel = 0) has standardised RMS 0 and keeps its divisor
        factor = np.where(standardised_rms > cap, standardised_rms / np.maximum(cap, 1e-300), 1.0)
        out[g] = (divisors * factor[None, :]).reshape(-1)
    return out


def separation_ratio(features: np.ndarray, groups: np.ndarray) -> float:
    """How far apart the groups lie for their spread: the smallest distance between two group
    mean trajectories divided by the RMS distance of a trajectory from its group's mean (feature
    units). 0 with a single group. Driving's two tasks: ~7.5, the platforms' robots ~8, the
    polynomial tasks ~3-4, the robot-arm tasks ~2 (training sets of the benchmark)."""
    feats = np.asarray(features, dtype=np.float64)
    g = np.asarray(groups)
    ids = np.unique(g)
    if len(ids) < 2:
        return 0.0
    centroids = np.stack([feats[g == k].mean(axis=0) for k in ids])
    within = np.sqrt(np.mean(np.concatenate([((feats[g == k] - centroids[i]) ** 2).sum(axis=1)
                                             for i, k in enumerate(ids)])))
    between = min(float(np.linalg.norm(a - b)) for i, a in enumerate(centroids) for b in centroids[i + 1:])
    return float(between / within) if within > 0 else float("inf")


def same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two labellings (N,) split the rows into the same sets, whatever the label numbers
    (e.g. a model's latent tasks of the demos and their task groups): every set of one is a set of
    the other. ValueError when their shapes differ."""
    a, b = np.asarray(a).reshape(-1), np.asarray(b).reshape(-1)
    if a.shape != b.shape:
        raise ValueError(f"labellings must have the same length; got {a.shape} and {b.shape}")
    pairs = np.unique(np.stack([a, b], axis=1), axis=0)
    return len(pairs) == len(np.unique(a)) == len(np.unique(b))


def label_alignment(standardized: np.ndarray, groups: np.ndarray, labels: np.ndarray) -> float:
    """Whether a labelled style deviates the same way from its group's mean in every group.

    standardized: (N, F) cluster-standardised features (`ClusterStandardizer.transform`, what
    `"cluster"` feeds the style encoder); groups: (N,) k-means group of each row; labels: (N,)
    style class per row, -1 for unlabelled. Per class, the mean standardised row of its members
    in each group; the cosine between two groups' means, averaged over every class and group pair
    (unitless, in [-1, 1]). About -1 where a task mirrors the style (polynomial y = b·p(x): the
    same style deviates by +d in one task and -d in the other), ~0 where the tasks vary in other
    coordinates (driving), > 0 where they share the style's direction. NaN when no class has
    members in two groups (nothing to compare).
    """
    x = np.asarray(standardized, dtype=np.float64)
    g = np.asarray(groups)
    y = np.asarray(labels)
    if x.ndim != 2 or g.shape != (len(x),) or y.shape != (len(x),):
        raise ValueError(f"standardized must be (N, F) with (N,) groups and labels; got {x.shape}, "
                         f"{g.shape}, {y.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("standardized features must be finite")
    cosines = []
    for c in np.unique(y[y >= 0]):
        means = [x[(y == c) & (g == k)].mean(axis=0) for k in np.unique(g) if np.any((y == c) & (g == k))]
        for i, a in enumerate(means):
            for b in means[i + 1:]:
                norm = float(np.linalg.norm(a) * np.linalg.norm(b))
                if norm > 0:
                    cosines.append(float(a @ b) / norm)
    return float(np.mean(cosines)) if cosines else float("nan")
