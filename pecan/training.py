"""`train_pecan`: fit PECAN (reconstruction + label cross-entropy, SPEC §2, plus the decoder-side
terms of `pecan.objectives` unless `PAPER_LOSSES` turns them off) to demonstrations.

Schedule (`pecan.stack.plateau_descent`, the loop every method shares): Adam on the full batch
(or minibatches with `batch_size`), the learning rate cut by `lr_decay` whenever the training loss
stalls for `patience` steps, stop after `max_lr_drops` cuts (the plateau) or `max_steps`.
`n_restarts` independent initialisations; the restart with the lowest final training loss
(measured deterministically, argmax task latent) is returned (`pecan.stack.train_restarts`).
While every restart leaves a latent task empty, up to `collapse_restarts` more are trained; with
trusted task groups they start with the task encoder fitted to the groups
(`start_task_encoder_at`, `PecanConfig.collapse_start`).

What the seed controls: one integer `seed` determines, through a `numpy.random.SeedSequence`, one
`torch.Generator` per restart (`pecan.stack.restart_generators`, the scheme every method shares),
which draws that restart's weight initialisation, every Gumbel noise sample, the minibatch order
and the latent-interpolation term's pairs and mixing weights; the seed itself also draws the
k-means++ initialisations of the task groups (`pecan.clusters`) that the style input, the
within-task reconstruction scale and the interpolation pairs use. Torch's and numpy's global RNGs
are neither used nor changed. Same data, config and seed give identical weights on the same CPU
build.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Callable

import numpy as np
import torch

from . import batched
from .batched import FullBatchObjective
from .checkpoint import build_net
from .clusters import (
    ClusterStandardizer,
    check_groups,
    label_alignment,
    same_partition,
    separation_ratio,
)
from .corners import canonical_order, check_label_corners
from .codec import TrajectoryCodec
from .config import PecanConfig
from .measured import StyleMeasure, measure_all, measured_term
from .model import PecanModel
from .objectives import reconstruction_weights
from .preprocessing import interpolation_matrix, whitening_projection
from .network import PecanNet, gumbel_straight_through, init_classifier, init_linear_layers, one_hot
from .stack import (
    PlateauSchedule, ProgressFn, check_label_values, check_seed, descend, plateau_descent, train_restarts,
)


def check_labels(labels: object, n: int, cfg: PecanConfig) -> tuple[np.ndarray, int]:
    """Validate style labels: ints in {-1 (unlabeled), 0..m-1}. Returns (labels, m).

    With `cfg.use_labels=False` the labels are ignored (may be None) and m is
    `cfg.n_label_classes` or 2^style_dim. Otherwise: at least 2 classes must be present; m is
    `cfg.n_label_classes` or 1 + the largest label; m != 2^style_dim warns (SPEC §2: the extremes of
    a d-dimensional style are its 2^d corners).
    """
    default_m = cfg.n_label_classes or 2**cfg.style_dim
    if not cfg.use_labels:
        return np.full(n, -1, dtype=np.int64), default_m
    if labels is None:
        raise ValueError("labels are required when cfg.use_labels is True (use_labels=False trains without)")
    arr = check_label_values(labels, n, cfg.n_label_classes)
    m = cfg.n_label_classes or int(arr.max()) + 1
    present = np.unique(arr[arr >= 0])
    if len(present) < 2:
        raise ValueError(
            f"PECAN needs style labels of at least 2 classes; got {len(present)} "
            f"({present.tolist()}); use ours-l (use_labels=False) to train without labels"
        )
    if m != 2**cfg.style_dim:
        warnings.warn(
            f"{m} label classes for style_dim={cfg.style_dim}: PECAN expects the 2^d = "
            f"{2**cfg.style_dim} extremes of the style range as label classes",
            stacklevel=3,
        )
    if len(present) < m:
        missing = sorted(set(range(m)) - set(present.tolist()))
        warnings.warn(f"label classes {missing} have no labeled trajectory", stacklevel=3)
    return arr, m


def _loss_terms(
    net: PecanNet,
    x: torch.Tensor,
    x_style: torch.Tensor,
    lab_idx: torch.Tensor,
    lab_y: torch.Tensor,
    cfg: PecanConfig,
    generator: torch.Generator | None,
    weights: torch.Tensor | None = None,
    encoded: dict[str, torch.Tensor] | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(reconstruction MSE, label CE) on features x (style encoder input x_style); Gumbel sample
    if a generator is given; `weights` (same shape as x) weigh the squared errors. `encoded`, if
    given, receives the style codes ("z_style", with gradient) and task logits ("logits") the
    pass computed, so the decoder-side terms reuse them instead of encoding again."""
    z_style = net.style(x_style)
    if generator is None:
        logits = net.task_logits(x)
        z_task = one_hot(logits.argmax(dim=-1), net.n_tasks, x.dtype)
    else:
        logits = net.task_logits(x)
        z_task = gumbel_straight_through(logits, cfg.gumbel_temperature, generator)
    if encoded is not None:
        encoded["z_style"], encoded["logits"] = z_style, logits
    diff = net.decode(z_task, z_style) - x
    recon = torch.mean(diff**2 if weights is None else diff**2 * weights)
    if len(lab_idx) and cfg.use_labels and cfg.ce_weight > 0:
        ce = torch.nn.functional.cross_entropy(net.classifier.forward(z_style[lab_idx]), lab_y)
    else:
        ce = torch.zeros(())
    return recon, ce


def _interp_term(
    net: PecanNet, x: torch.Tensor, x_style: torch.Tensor, pairs: tuple[torch.Tensor, torch.Tensor],
    cfg: PecanConfig, generator: torch.Generator, weights: torch.Tensor | None,
    encoded: dict[str, torch.Tensor] | None = None,
) -> torch.Tensor:
    """Latent-interpolation loss: for sampled pairs (i, j) of demos of one task group, decode
    (1 - λ) z_i + λ z_j in i's latent task and compare with (1 - λ) x_i + λ x_j (codes and task
    detached: the term shapes the decoder between the demonstrations, not the encoders).
    `encoded`: the full-batch pass's codes and task logits (`_loss_terms`), reused (the same
    numbers) instead of encoding all demos again."""
    first, second = pairs
    pick = torch.randint(len(first), (cfg.interp_samples,), generator=generator)
    # row gathers without gradient go through index_select: the same rows, a third of the time of
    # advanced indexing on these sizes
    i, j = first.index_select(0, pick), second.index_select(0, pick)
    lam = torch.rand((len(i), 1), generator=generator)
    with torch.no_grad():
        if encoded is None:
            z = net.style(x_style)
            onehot = net.task_onehot(x.index_select(0, i))
        else:
            z = encoded["z_style"].detach()
            onehot = one_hot(encoded["logits"].detach().argmax(dim=-1).index_select(0, i), net.n_tasks, x.dtype)
    keep = 1 - lam
    zmix = keep * z.index_select(0, i) + lam * z.index_select(0, j)
    target = keep * x.index_select(0, i) + lam * x.index_select(0, j)
    diff = net.decode(onehot, zmix) - target
    return torch.mean(diff**2 if weights is None else diff**2 * weights.index_select(0, i))


def _full_batch_terms(
    net: PecanNet, x: torch.Tensor, x_style: torch.Tensor, lab_idx: torch.Tensor, lab_y: torch.Tensor,
    cfg: PecanConfig, generator: torch.Generator, weights: torch.Tensor | None,
    pairs: tuple[torch.Tensor, torch.Tensor], encoded: dict[str, torch.Tensor],
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """`_loss_terms` and `_interp_term` of one full-batch step in one pass of the decoder: the
    demos' latents and the interpolation term's mixed codes are decoded as one batch (the same
    random draws in the same order, the same losses; one decoder pass forwards and backwards
    instead of two, about a fifth of a step). Returns (reconstruction, label CE, interpolation)."""
    z_style = net.style(x_style)
    logits = net.task_logits(x)
    z_task = gumbel_straight_through(logits, cfg.gumbel_temperature, generator)
    encoded["z_style"], encoded["logits"] = z_style, logits
    first, second = pairs
    pick = torch.randint(len(first), (cfg.interp_samples,), generator=generator)
    i, j = first.index_select(0, pick), second.index_select(0, pick)
    lam = torch.rand((len(i), 1), generator=generator)
    with torch.no_grad():
        z = z_style.detach()
        onehot = one_hot(logits.detach().argmax(dim=-1).index_select(0, i), net.n_tasks, x.dtype)
    keep = 1 - lam
    zmix = keep * z.index_select(0, i) + lam * z.index_select(0, j)
    target = keep * x.index_select(0, i) + lam * x.index_select(0, j)
    n = x.shape[0]
    decoded = net.decode(torch.cat([z_task, onehot]), torch.cat([z_style, zmix]))
    diff, diff_mix = decoded[:n] - x, decoded[n:] - target
    if weights is None:
        recon, interp = torch.mean(diff**2), torch.mean(diff_mix**2)
    else:
        recon, interp = torch.mean(diff**2 * weights), torch.mean(diff_mix**2 * weights.index_select(0, i))
    if len(lab_idx) and cfg.use_labels and cfg.ce_weight > 0:
        ce = torch.nn.functional.cross_entropy(net.classifier.forward(z_style[lab_idx]), lab_y)
    else:
        ce = torch.zeros(())
    return recon, ce, interp


def _group_pairs(groups: np.ndarray | None, n: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Every ordered pair (i, j), i != j, of training demos in one group (all demos if no groups)."""
    g = np.zeros(n, dtype=int) if groups is None else np.asarray(groups)
    i, j = np.nonzero((g[:, None] == g[None, :]) & ~np.eye(n, dtype=bool))
    return torch.from_numpy(i), torch.from_numpy(j)


class _Measured:
    """What the measured-style term needs, fixed for a training run (`pecan.measured`)."""

    def __init__(self, measure: StyleMeasure, codec: TrajectoryCodec, feats: np.ndarray,
                 groups: np.ndarray | None, style_dim: int) -> None:
        n = feats.shape[0]
        if len(measure.context) != n:
            raise ValueError(f"StyleMeasure.context needs one entry per trajectory ({n}); got {len(measure.context)}")
        self.measure, self.codec = measure, codec
        steps = codec.out_len if measure.steps is None else int(measure.steps)
        if steps < 2:
            raise ValueError(f"StyleMeasure.steps must be >= 2; got {measure.steps}")
        self.resample = None if steps == codec.seq_len else torch.as_tensor(
            interpolation_matrix(codec.seq_len, steps), dtype=torch.float32)
        self.scale = measure.checked_scale(style_dim)
        g = np.zeros(n, dtype=int) if groups is None else np.asarray(groups)
        self.group_rows = [np.nonzero(g == k)[0] for k in np.unique(g)]
        with torch.no_grad():  # the demos as the decoder can give them back (codec round trip)
            styles = measure_all(measure, self.states(torch.from_numpy(feats)), list(measure.context))
        if styles.shape != (n, style_dim) or not bool(torch.isfinite(styles).all()):
            raise ValueError(
                f"the style measure must give ({n}, {style_dim}) finite styles for the training "
                f"demos; got shape {tuple(styles.shape)}"
            )
        self.demo_styles = styles.float()
        self.low, self.high = self.demo_styles.min(dim=0).values, self.demo_styles.max(dim=0).values

    def states(self, features: torch.Tensor) -> torch.Tensor:
        """Decoder features -> states at the measure's `steps` (differentiable)."""
        coarse = self.codec.states_torch(features, resample=False).float()
        return coarse if self.resample is None else torch.einsum("sl,bld->bsd", self.resample, coarse)

    def term(self, net: PecanNet, x: torch.Tensor, x_style: torch.Tensor, labels: torch.Tensor,
             cfg: PecanConfig, generator: torch.Generator,
             encoded: dict[str, torch.Tensor] | None = None, n_samples: int | None = None) -> torch.Tensor:
        """The measured term; `encoded`: the full-batch pass's codes (with gradient) and task
        logits, reused instead of encoding the demos again; n_samples: points drawn in the box
        (None: `cfg.measure_samples`)."""
        with torch.no_grad():
            if encoded is None:
                onehots = net.task_onehot(x)
            else:
                onehots = one_hot(encoded["logits"].detach().argmax(dim=-1), net.n_tasks, x.dtype)
        codes = net.style(x_style) if encoded is None else encoded["z_style"]

        def decode_states(onehot: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
            return self.states(net.decode(onehot, z))

        return measured_term(
            decode_states, codes, onehots, self.group_rows, self.demo_styles, labels >= 0,
            self.measure, self.scale, self.low, self.high, n_samples or cfg.measure_samples, generator,
        )


def _weighted(weight: float, term: torch.Tensor) -> torch.Tensor:
    """weight * term; a weight of 1 is skipped (exactly the same number and gradient, one
    multiplication less forwards and backwards)."""
    return term if weight == 1.0 else weight * term


# Whether full-batch restarts without the measured term train side by side with hand-written
# gradients (`pecan.batched`: the same objective, schedule and random draws, ~2.3x faster); False
# trains every restart through autograd (`_fit_restart`), e.g. to compare the two.
SIDE_BY_SIDE = True

# Points in the interface's box the measured term is scored on when the restarts are compared.
SCORE_MEASURE_SAMPLES = 256


def _fit_restart(
    net: PecanNet,
    x: torch.Tensor,
    x_style: torch.Tensor,
    labels: torch.Tensor,
    cfg: PecanConfig,
    generator: torch.Generator,
    report: Callable[[float], None],
    weights: torch.Tensor | None = None,
    pairs: tuple[torch.Tensor, torch.Tensor] | None = None,
    measured: "_Measured | None" = None,
) -> int:
    """Optimise one initialisation in place; returns the number of steps taken."""
    all_idx = torch.nonzero(labels >= 0).flatten()
    lab_y = labels[all_idx]
    lab_rows = torch.arange(len(all_idx))
    n = x.shape[0]
    full_batch = cfg.batch_size is None or cfg.batch_size >= n
    use_interp = cfg.interp_weight > 0 and pairs is not None and len(pairs[0]) > 0

    def epoch(step: int, opt: torch.optim.Optimizer) -> float:
        if full_batch:
            batches = [None]  # every row: no index (the same numbers, one gather less a step)
        else:
            perm = torch.randperm(n, generator=generator)
            batches = list(torch.split(perm, cfg.batch_size))
        total = 0.0
        for rows in batches:
            encoded: dict[str, torch.Tensor] | None = None
            interp = None
            if rows is None and use_interp:  # full batch: one pass gives every term (and the codes)
                encoded = {}
                recon, ce, interp = _full_batch_terms(net, x, x_style, all_idx, lab_y, cfg, generator, weights,
                                                      pairs, encoded)
            elif rows is None:
                encoded = {}
                recon, ce = _loss_terms(net, x, x_style, all_idx, lab_y, cfg, generator, weights, encoded)
            else:  # minibatch: the CE term sees every labeled trajectory (as the reference does)
                w = None if weights is None else weights[rows]
                recon, _ = _loss_terms(net, x[rows], x_style[rows], all_idx[:0], labels[:0], cfg, generator, w)
                _, ce = _loss_terms(net, x[all_idx], x_style[all_idx], lab_rows, lab_y, cfg, None)
            loss = _weighted(cfg.recon_weight, recon) + _weighted(cfg.ce_weight, ce)
            if use_interp:
                if interp is None:
                    interp = _interp_term(net, x, x_style, pairs, cfg, generator, weights, encoded)
                loss = loss + _weighted(cfg.interp_weight, interp)
            if measured is not None and step % cfg.measure_every == 0:
                # every measure_every-th step, weighted measure_every times: the same mean weight
                loss = loss + cfg.measure_weight * cfg.measure_every * measured.term(
                    net, x, x_style, labels, cfg, generator, encoded)
            descend(opt, loss)
            total += loss.item() * (n if rows is None else len(rows)) / n
        return total

    return plateau_descent(net.parameters(), schedule(cfg), epoch, report)


# Full-batch Adam steps (at cfg.lr) that fit an extra restart's task encoder to the task groups
# before it trains (`PecanConfig.collapse_start`). Set once, not tuned: with 200 at lr 3e-3 every
# platforms model of the benchmark and its sweeps separates the three robots (docs/pecan.md,
# "Where the extra restarts start").
TASK_START_STEPS = 200


def start_task_encoder_at(net: PecanNet, x: torch.Tensor, groups: torch.Tensor, lr: float,
                          steps: int = TASK_START_STEPS) -> PecanNet:
    """Fit `net`'s task encoder alone so that demo i's most likely latent task is groups[i].

    Full-batch Adam on the cross-entropy of the task logits (no Gumbel noise, so no randomness);
    the style encoder, decoder and classifier are not touched. Returns `net` (changed in place).
    """
    opt = torch.optim.Adam(net.task_encoder.parameters(), lr=lr)
    for _ in range(steps):
        opt.zero_grad(set_to_none=True)
        torch.nn.functional.cross_entropy(net.task_logits(x), groups).backward()
        opt.step()
    net.zero_grad(set_to_none=True)
    return net


def _train_reference(trajectories: object, labels: object, cfg: PecanConfig, seed: int,
                     progress: ProgressFn | None, method: str, style_measure: object | None,
                     task_groups: object | None) -> PecanModel:
    """`train_pecan` with loop="reference": the labels checked as usual, declared corners unused
    (the reference's classifier starts at random); a style measure or task groups are refused
    (the reference has neither)."""
    from .reference import train_reference

    if style_measure is not None or task_groups is not None:
        raise ValueError('loop="reference" (the reference code) uses neither a style measure nor task groups')
    if isinstance(trajectories, np.ndarray) and trajectories.ndim == 2:
        trajectories = trajectories[None]
    y_np, n_classes = check_labels(labels, len(trajectories), cfg)  # type: ignore[arg-type]
    return train_reference(trajectories, y_np, n_classes, cfg, seed, progress, method)


def schedule(cfg: PecanConfig) -> PlateauSchedule:
    """PECAN's plateau schedule: the loss checked every epoch, a relative tolerance, no minimum."""
    return PlateauSchedule(lr=cfg.lr, max_steps=cfg.max_steps, patience=cfg.patience, lr_decay=cfg.lr_decay,
                           max_lr_drops=cfg.max_lr_drops, rel_tol=cfg.tolerance)


def train_pecan(
    trajectories: object,
    labels: object,
    cfg: PecanConfig,
    seed: int = 0,
    progress: ProgressFn | None = None,
    method: str = "pecan",
    label_corners: object | None = None,
    style_measure: StyleMeasure | None = None,
    task_groups: object | None = None,
) -> PecanModel:
    """Train PECAN on demonstrations and return the fitted `PecanModel`.

    trajectories: float array (N, T, D) of states, or a list of (T_i, D) arrays (resampled inside).
    labels: int array (N,), -1 = unlabeled, 0..m-1 = style label class (ignored, may be None, when
      `cfg.use_labels` is False). seed: see the module docstring. progress(step, total, loss): called
      up to ~200 times per run and once at the end with step == total; `total` is
      n_restarts * max_steps (early stopping jumps ahead). method: the name stored in the model.
    label_corners: optional (m, style_dim) array of ±1, the corner of the style cube each label
      class stands for (`pecan.corners`); with `classifier_init="corners"` the classifier starts
      there, and the result does not depend on how the classes are numbered. Without it training
      follows the paper (a random classifier start).
    style_measure: an environment's differentiable style measure (`pecan.measured.StyleMeasure`,
      context per trajectory); with it and `cfg.measure_weight > 0` the loss adds the
      measured-style term, so one latent point decodes to one measured style in every task.
    task_groups: optional (N,) ints, the known task of every trajectory (e.g. the environment task
      it was recorded in), exactly `cfg.n_tasks` distinct values. They replace the unsupervised
      k-means task groups wherever those are used (the style encoder's standardisation, the
      within-task reconstruction scale, the interpolation pairs, the measured term's groups);
      the task encoder is not trained on them (only an extra restart, trained after the first
      ones all left a latent task empty, starts fitted to them: `cfg.collapse_start`). Use them
      when they are known: where the tasks lie closer together than their styles spread,
      k-means may group by style (robot-arm did in feature units; the robot study passes them,
      docs/robot.md).
    """
    if not isinstance(cfg, PecanConfig):
        raise ValueError(f"cfg must be a PecanConfig; got {type(cfg).__name__}")
    seed = check_seed(seed)
    if cfg.loop == "reference":  # the reference code's loop (`pecan.reference`, PecanConfig.paper)
        return _train_reference(trajectories, labels, cfg, seed, progress, method, style_measure, task_groups)
    started = time.perf_counter()
    codec = TrajectoryCodec.fit(trajectories, cfg.seq_len, cfg.representation, cfg.normalization)
    feats = codec.features(trajectories)
    x = torch.from_numpy(feats)
    n = x.shape[0]
    if n < cfg.n_tasks:
        warnings.warn(f"{n} trajectories for n_tasks={cfg.n_tasks}: some tasks cannot be seen", stacklevel=2)
    y_np, n_classes = check_labels(labels, n, cfg)
    corners = order = None
    if label_corners is not None:
        corners = check_label_corners(label_corners, n_classes, cfg.style_dim)
        order = canonical_order(corners)  # train class j = the caller's class order[j]
        to_canonical = np.empty(n_classes, dtype=np.int64)
        to_canonical[order] = np.arange(n_classes)
        y_np = np.where(y_np >= 0, to_canonical[np.maximum(y_np, 0)], -1)
        corners = corners[order]
    y = torch.from_numpy(y_np)

    standardizer = groups = None
    separation = alignment = float("nan")
    known = None if task_groups is None else check_groups(task_groups, n, cfg.n_tasks)
    use_measure = style_measure is not None and cfg.measure_weight > 0
    if cfg.style_normalization != "pooled" or cfg.recon_scale != "pooled" or cfg.interp_weight > 0 or use_measure:
        fitted = ClusterStandardizer.fit(feats, cfg.n_tasks, codec.std, int(seed), known, space=cfg.group_space)
        groups = fitted.assign(feats) if known is None else known  # known groups are used as given
        misplaced = 0 if known is None else int(np.sum(fitted.assign(feats) != known))
        if misplaced:
            warnings.warn(
                f"{misplaced} of {n} trajectories lie nearer another "
                "task group's mean than their own: the style encoder sees them standardised by their "
                "own group in training but by the nearest one when encoded later",
                stacklevel=2,
            )
        separation = separation_ratio(feats, groups)
        alignment = label_alignment(fitted.transform(feats, known), groups, y_np)
        if cfg.style_normalization == "aligned":  # each group's sign chosen by the labelled styles
            fitted = fitted.aligned(feats, groups, y_np)
        standardizer = fitted if cfg.style_normalization in ("cluster", "both", "aligned") else None
    # each demo standardised by its own group (k-means' or the known one), not the nearest centre
    x_style = x if standardizer is None else torch.from_numpy(standardizer.transform(feats, groups))
    if cfg.style_normalization == "both":
        x_style = torch.cat([x, x_style], dim=-1)
    weights = None
    if cfg.recon_scale == "cluster":
        w = reconstruction_weights(feats, groups, codec.state_dim, cfg.recon_floor)
        weights = torch.from_numpy(w.astype(np.float32))
    pairs = _group_pairs(groups, n) if cfg.interp_weight > 0 else None
    measured = _Measured(style_measure, codec, feats, groups, cfg.style_dim) if use_measure else None

    proj = whitening_projection(x.numpy(), cfg.whitening_eps) if cfg.encoder_input == "whitened" and n > 1 else None

    def build(gen: torch.Generator) -> PecanNet:
        net = build_net(cfg, codec.n_features, n_classes, None if proj is None else proj.shape[1])
        init_linear_layers(net, gen)
        if proj is not None:
            net.input_projection.copy_(torch.from_numpy(proj).float())
        init_classifier(net.classifier, cfg.classifier_init, gen, cfg.classifier_scale, corners)
        return net

    def score(net: PecanNet) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        recon, ce = _loss_terms(net, x, x_style, torch.nonzero(y >= 0).flatten(), y[y >= 0], cfg, None, weights)
        loss = cfg.recon_weight * recon + cfg.ce_weight * ce
        if measured is not None:  # the measured term is part of the loss: it picks the restart too
            with torch.no_grad():  # on fixed points (one generator seeded 0 for every restart)
                loss = loss + cfg.measure_weight * measured.term(
                    net, x, x_style, y, cfg, torch.Generator().manual_seed(0), n_samples=SCORE_MEASURE_SAMPLES)
        return loss, recon, ce

    def uses_every_task(net: PecanNet) -> bool:
        """Whether the demos' most likely latent tasks cover all n_tasks. It does not check the
        partition: a restart can fill every latent task with a demo in the wrong one (the robot
        study's preparation checks that, `study.models.task_map.misplaced_demos`)."""
        with torch.no_grad():
            return len(torch.unique(net.task_logits(x).argmax(-1))) == cfg.n_tasks

    use_collapse_rule = cfg.collapse_restarts > 0 and n >= cfg.n_tasks
    # an extra restart may start from any fitted groups (given or k-means): it is an initialisation,
    # judged by the same loss and coverage as every restart (as the challenger is)
    trusted = groups is not None
    start_at_groups = use_collapse_rule and trusted and cfg.collapse_start == "groups"
    # the challenger (cfg.group_challenger): any fitted groups, trusted or not; the loss decides
    use_challenger = cfg.group_challenger and groups is not None and n >= cfg.n_tasks
    group_targets = None if groups is None else torch.from_numpy(np.asarray(groups, dtype=np.int64))

    def build_at_groups(gen: torch.Generator) -> PecanNet:
        return start_task_encoder_at(build(gen), x, group_targets, cfg.lr)

    def partitions_as_groups(net: PecanNet) -> bool:
        with torch.no_grad():
            return same_partition(net.task_logits(x).argmax(-1).numpy(), groups)

    def build_challenger(gen: torch.Generator) -> PecanNet:
        """Started at the groups and its task encoder held there (trained with it, robot-arm's
        challengers drifted back to the merge: docs/pecan.md, "The group challenger")."""
        net = build_at_groups(gen)
        net.task_encoder.requires_grad_(False)
        return net

    full_batch = cfg.batch_size is None or cfg.batch_size >= n
    objective = None
    if SIDE_BY_SIDE and full_batch and measured is None and proj is None:
        objective = FullBatchObjective(x, x_style, y, weights, pairs, n_classes, cfg.recon_weight, cfg.ce_weight,
                                       cfg.interp_weight, cfg.interp_samples, cfg.gumbel_temperature, cfg.use_labels)

    def held_task_encoder(net: PecanNet) -> bool:
        return not any(p.requires_grad for p in net.task_encoder.parameters())

    def fast(net: PecanNet) -> bool:
        """Whether `pecan.batched` trains this network: a layout it differentiates, every
        parameter trained or the whole task encoder held (the challenger)."""
        others = [p for name, p in net.named_parameters() if not name.startswith("task_encoder.")]
        return objective is not None and batched.supports(net) and all(p.requires_grad for p in others) and (
            held_task_encoder(net) or all(p.requires_grad for p in net.task_encoder.parameters()))

    def fit(net: PecanNet, gen: torch.Generator, report: Callable[[float], None]) -> int:
        if fast(net):
            return batched.fit_side_by_side([net], [gen], objective, schedule(cfg), report,
                                            train_task=not held_task_encoder(net))[0]
        return _fit_restart(net, x, x_style, y, cfg, gen, report, weights, pairs, measured)

    def fit_together(nets: list[PecanNet], gens: list[torch.Generator], report: Callable[[float], None]) -> list[int]:
        if all(fast(net) and not held_task_encoder(net) for net in nets):
            return batched.fit_side_by_side(nets, gens, objective, schedule(cfg), report)
        return [_fit_restart(net, x, x_style, y, cfg, gen, report, weights, pairs, measured)
                for net, gen in zip(nets, gens)]

    best = train_restarts(
        seed, cfg.n_restarts, cfg.max_steps, build, fit,
        score, progress, cfg.num_threads,
        acceptable=uses_every_task if use_collapse_rule else None,
        extra_restarts=cfg.collapse_restarts if use_collapse_rule else 0,
        build_extra=build_at_groups if start_at_groups else None,
        check_winner=partitions_as_groups if use_challenger else None,
        build_challenger=build_challenger if use_challenger else None,
        fit_together=fit_together if objective is not None else None,
    )
    best_net = best.net
    best_net.requires_grad_(True)  # a challenger's held task encoder is a trainable network again
    if order is not None:  # the classifier's rows back in the caller's class numbering
        with torch.no_grad():
            back = torch.as_tensor(np.argsort(order))
            best_net.classifier.weight.copy_(best_net.classifier.weight[back].clone())
            best_net.classifier.bias.copy_(best_net.classifier.bias[back].clone())
    info = dataclasses.replace(best.info, seconds=time.perf_counter() - started, separation=float(separation),
                               alignment=float(alignment))
    return PecanModel(best_net, cfg, codec, n_classes, method=method, info=info, standardizer=standardizer)
