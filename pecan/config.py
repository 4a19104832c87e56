"""`PecanConfig`: every setting of a PECAN model and of its training, with checked defaults.

Defaults follow the reference (SPEC §2: 30 resampled steps, encoders in->64->16->out, decoder
(|T|+d)->16->64->out, Gumbel temperature 1, equal loss weights) except where measurement showed a
cheaper or more robust choice (full-batch Adam with a plateau LR schedule and early stopping instead
of 6000 epochs at batch 8; per-step input normalisation; the style encoder's input standardised
within unsupervised task clusters; restarts picking the lowest training loss). See docs/pecan.md
for the measurements behind the defaults.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

ACTIVATIONS = ("tanh", "relu", "elu")
CLASSIFIER_INITS = ("corners", "zero", "random")
REPRESENTATIONS = ("states", "deltas", "actions")
LOOPS = ("ours", "reference")
NORMALIZATIONS = ("step", "dim")
ENCODER_INPUTS = ("whitened", "features")
STYLE_NORMALIZATIONS = ("auto", "cluster", "pooled", "both")
# style_normalization="auto" standardises within the k-means groups alone ("cluster") when the
# groups lie at least AUTO_SEPARATION within-group RMS distances apart and the labelled styles do
# not mirror between them (label alignment >= AUTO_ALIGNMENT), else "both" (pecan.clusters).
AUTO_SEPARATION = 5.0
AUTO_ALIGNMENT = -0.5
RECON_SCALES = ("pooled", "cluster")
COLLAPSE_STARTS = ("groups", "random")
GROUP_SPACES = ("states", "features")  # where pecan.clusters finds and assigns task groups
STYLE_CENTRES = ("mean", "labelled")  # where a task group's style standardisation is centred


@dataclass(frozen=True)
class PecanConfig:
    """Settings of a PECAN model and its training. Only `n_tasks` and `style_dim` are required.

    Model
      n_tasks: number of tasks |T| (size of the one-hot task latent), >= 1.
      style_dim: dimension d of the canonical style space [-1, 1]^d, >= 1.
      seq_len: trajectories are linearly resampled to this many steps inside (None: keep the
        training length). Decoded trajectories are resampled back to the training length.
      representation: "states" (normalised absolute states), "deltas" (first state followed by
        normalised per-step differences) or "actions" (the reference code's input: states picked
        at `seq_len` indices, only the `seq_len - 1` per-step differences, unscaled; needs
        loop="reference", `pecan.codec.ActionCodec`); decoding always returns states.
      normalization: "step" standardises every resampled step and dimension on its own (so the
        differences between demonstrations weigh the same at every step), "dim" one mean/std per
        state dimension.
      encoder_input: "whitened" feeds the encoders the features after regularised PCA whitening
        fitted on the training set (`preprocessing.whitening_projection`, with `whitening_eps`),
        so a style that changes few states by little (the highway gap) is as visible to the
        encoders as the task or the speed; "features" feeds them the normalised features. The
        decoder always reconstructs the normalised features.
      style_normalization: what the style encoder sees. "auto" (default): "cluster" when the
        k-means task groups of the training set lie at least `AUTO_SEPARATION` (5) within-group
        RMS distances apart (`pecan.clusters.separation_ratio`; driving ~7.5, platforms ~8) and
        the labelled styles do not mirror between the groups (`pecan.clusters.label_alignment`
        >= `AUTO_ALIGNMENT`, -0.5; driving 0, platforms 0.24, every polynomial set ~-1), else
        "both" (robot-arm's groups at ~2; the polynomial family, where "cluster" collapsed
        monotonicity to 0.02-0.13 even at separation 5-7.3); `pecan.clusters.auto_normalization`.
        The trained model's config holds the resolved choice, `info.separation` and
        `info.alignment` the two figures (docs/pecan.md, "One default across environments").
        "cluster": each trajectory's features minus the mean trajectory of its k-means group
        (k = n_tasks, fitted on the training set without task labels; `pecan.clusters`),
        divided per state dimension by the group's RMS deviation, so the variation within a task
        is on a unit scale however far apart the tasks lie; "pooled": the same features as the
        task encoder (the codec's statistics pooled over all tasks); "both": the two side by side,
        so the encoder sees the within-task variation on a unit scale and still knows the task (standardising
        within a group removes the task's offset but not a task that mirrors or turns the
        style: in the polynomial tasks y = p(x)·b the same style deviates by +d and -d). The task encoder and the decoder always use the
        pooled features.
      style_centre: where each task group's standardisation of the style encoder's input is
        centred (with "cluster" or "both"). "mean" (default): the mean trajectory of the group's
        demos. "labelled": the mean of the group's labelled demos, each label class weighted
        alike (with the extremes labelled, the centre of the demonstrated style box), in every
        group that holds every label class of the training set, else the group's mean; the scale
        is the RMS deviation from that centre. Why: the unlabelled demos' styles differ between
        tasks by chance (the follow-up study's highway demos average 62 km/h, its intersection
        demos 75), so a group's mean puts one style at different standardised inputs in different
        tasks and the style encoder must undo the offset from a few demos. Measured, not
        adopted: it lowers the study set's inconsistency (0.39 -> 0.34, 8 model seeds) and raises
        the benchmark's (0.27 -> 0.32, driving selections 0-9; docs/pecan.md, "Where a task's
        style input is centred").
      group_space: where the k-means task groups are found and a trajectory's nearest group is
        measured. "states" (default): in the states' own units (the codec's features times its
        std), where a task's offset is as large as it is; "features": in the codec's
        standardised features (the behaviour until the field existed, and of checkpoints without
        it), where the steps the styles move get as much weight as the task and the robot-arm
        groups followed the style in 17 of 20 training sets (docs/pecan.md, "Task groups").
      encoder_hidden / decoder_hidden: hidden layer widths of the encoders / the decoder.
      activation: hidden activation, one of "tanh", "relu", "elu".
      task_activations: the task encoder's activation after each hidden layer (one per
        `encoder_hidden` entry; None: `activation` everywhere). The reference code's task encoder
        is ReLU then tanh (`PecanConfig.paper`).
      classifier_init: "corners" starts class c's classifier weights at the corner of {-1, 1}^d
        the data declares for it (`train_pecan(..., label_corners=...)`, `pecan.corners`), so the
        cross-entropy pulls each label towards its own corner and the label square is not
        twisted; without declared corners it is "random", as in the paper. "zero": zero
        weights. "random": Xavier-uniform.
      gumbel_temperature: temperature of the straight-through Gumbel-softmax task latent.
    Loss
      recon_weight, ce_weight: weights of the reconstruction MSE and of the label cross-entropy.
      recon_scale: what the reconstruction error is measured in. "pooled" (the paper's loss): the
        codec's features; "cluster": each demo's error per step and state dimension divided by its
        k-means task group's spread there (floored at `recon_floor` × the group's largest spread
        of that dimension, or of all its dimensions when the group moves this one by less than
        `pecan.objectives.STILL_FRACTION` of that), so within-task differences (the highway gap) must be reproduced
        however far apart the tasks lie (`pecan.objectives`).
      interp_weight, interp_samples: weight and batch size of the latent-interpolation term: pairs
        of demos of one task group, their codes mixed with a uniform weight λ, decoded in the
        pair's latent task and compared with the same mix of the two demos' features, so the
        decoder interpolates between demonstrations instead of extrapolating (0 = off, the paper).
        recon_scale="cluster" and interp_weight=1 are the defaults because they make the decoded
        space, what a participant clicks, agree across tasks (docs/pecan.md, "Where users click");
        `PAPER_LOSSES` restores the paper's two losses (the `pecan-paper` method).
      measure_weight, measure_samples: weight of the measured-style term and its number of points
        drawn in the interface's box per step (`pecan.measured`); the term is added only when
        `train_pecan` is given a `StyleMeasure` (an environment's differentiable style measure).
      measure_transfer_weight: weight of the term's demo-transfer part (each demo's code decoded
        in every task must measure like the demo) relative to its agreement and range parts.
        Default 1 (all three alike). 3 was chosen from 1 / 3 / 5 / 10 on driving's benchmark
        selections 0-9 (inconsistency 0.333 -> 0.267) and not adopted: on selections 10-19 and
        100-119 it lowered decoded monotonicity (0.917 -> 0.830, 0.912 -> 0.894) for an
        inconsistency gain on one of the two (docs/pecan.md, "The demo-transfer weight").
      measure_every: the term is evaluated on every `measure_every`-th step only, weighted
        `measure_every` times `measure_weight` there (the same mean weight; fewer measured steps
        make training cheaper).
      use_labels: False trains without the classifier loss (the Ours-L ablation).
      n_label_classes: number of label classes m (None: 1 + the largest label given).
    Optimisation
      lr: Adam learning rate; batch_size: None = full batch (one step = one epoch).
      max_steps: hard cap on optimiser steps per restart.
      patience, tolerance: the learning rate is multiplied by `lr_decay` when the training loss has
        not improved by a relative `tolerance` for `patience` steps; training stops after
        `max_lr_drops` such drops (the loss plateau) or at `max_steps`.
      n_restarts: independent initialisations trained per call; the one with the lowest final
        training loss (no extra supervision) is returned.
      collapse_restarts: extra initialisations allowed, one at a time, while every restart so far
        leaves a latent task with no training demo (two tasks merged into one: seen on platforms,
        on robot-arm and in Ours-L on the polynomials); with it > 0 a restart that uses every
        latent task is preferred to one that does not, the lowest loss deciding within each kind.
        Default 8: platforms restarts merge two robots often (held-out seeds needed up to the 8th
        restart; docs/pecan.md, "Merged tasks" and "Still dimensions"); 0 = restarts chosen by
        loss alone, as before.
      collapse_start: how those extra restarts start. "groups" (default): their task encoder is
        first fitted alone (`pecan.training.TASK_START_STEPS` full-batch Adam steps of
        cross-entropy, no noise) to put every demo in its task group's latent task, when the groups
        are trustworthy: given as `task_groups`, or k-means groups lying at least
        `AUTO_SEPARATION` apart (driving, platforms); otherwise, and with "random", an extra restart
        starts like the first ones. Then it trains as any restart, with the same losses. Why: on
        platforms most random restarts merge two robots, and benchmark run 15 did in all ten
        (docs/pecan.md, "Where the extra restarts start").
      group_challenger: when the chosen restart's latent tasks do not split the demos as the
        task groups do (k-means, trusted or not, or given as `task_groups`), one more restart, the
        challenger, is trained: its task encoder is first fitted to the groups as above and held
        there while the rest trains; it is kept if it wins on the usual terms (every latent task
        used, then the lower loss); `pecan.stack.train_restarts`'s `check_winner`. Why: on
        robot-arm both restarts can end with demos of two tasks in one latent task at a loss of
        4e-2 to 1e-1, where the groups' partition trains to 1e-5 (benchmark runs 9 and 13,
        held-out seeds 102 and 104; docs/pecan.md, "The group challenger"). A winner that splits
        the demos as the groups do is returned as before, at no cost. False: no challenger.
      num_threads: torch intra-op threads during training (1 is fastest for these tiny networks);
        None leaves torch's setting alone.
      loop: "ours" (the schedule above, `pecan.training`) or "reference" (the reference code's
        loop, `pecan.reference`: one initialisation from `torch.manual_seed(seed)`'s stream,
        `max_steps` epochs of shuffled `batch_size` minibatches, torch's Adam at `lr`, no early
        stopping, so patience, tolerance, lr_decay and max_lr_drops are unused). It refuses the
        settings only our loop has (restarts, task groups, decoder-side terms, declared corners).
        `PecanConfig.paper` is the preset.
    """

    n_tasks: int
    style_dim: int
    seq_len: int | None = 30
    representation: str = "states"
    normalization: str = "step"
    encoder_input: str = "features"
    whitening_eps: float = 1e-2
    style_normalization: str = "auto"
    group_space: str = "states"
    style_centre: str = "mean"
    encoder_hidden: tuple[int, ...] = (64, 16)
    decoder_hidden: tuple[int, ...] = (16, 64)
    activation: str = "relu"
    task_activations: tuple[str, ...] | None = None
    classifier_init: str = "corners"
    classifier_scale: float = 8.0
    gumbel_temperature: float = 1.0
    recon_weight: float = 1.0
    ce_weight: float = 1.0
    recon_scale: str = "cluster"
    recon_floor: float = 0.1
    interp_weight: float = 1.0
    interp_samples: int = 64
    measure_weight: float = 1e-4
    measure_transfer_weight: float = 1.0
    measure_samples: int = 64
    measure_every: int = 1
    use_labels: bool = True
    n_label_classes: int | None = None
    lr: float = 3e-3
    batch_size: int | None = None
    max_steps: int = 1500
    patience: int = 100
    tolerance: float = 1e-3
    lr_decay: float = 0.3
    max_lr_drops: int = 3
    n_restarts: int = 2
    collapse_restarts: int = 8
    collapse_start: str = "groups"
    group_challenger: bool = True
    num_threads: int | None = 1
    loop: str = "ours"

    def __post_init__(self) -> None:
        object.__setattr__(self, "encoder_hidden", tuple(int(h) for h in self.encoder_hidden))
        object.__setattr__(self, "decoder_hidden", tuple(int(h) for h in self.decoder_hidden))
        if self.task_activations is not None:
            object.__setattr__(self, "task_activations", tuple(str(a) for a in self.task_activations))
        _check_int(self.n_tasks, "n_tasks", 1)
        _check_int(self.style_dim, "style_dim", 1)
        if self.seq_len is not None:
            _check_int(self.seq_len, "seq_len", 2)
        if self.representation not in REPRESENTATIONS:
            raise ValueError(
                f"representation must be one of {REPRESENTATIONS}; got {self.representation!r}"
            )
        if self.normalization not in NORMALIZATIONS:
            raise ValueError(f"normalization must be one of {NORMALIZATIONS}; got {self.normalization!r}")
        if self.encoder_input not in ENCODER_INPUTS:
            raise ValueError(f"encoder_input must be one of {ENCODER_INPUTS}; got {self.encoder_input!r}")
        if self.style_normalization not in STYLE_NORMALIZATIONS:
            raise ValueError(
                f"style_normalization must be one of {STYLE_NORMALIZATIONS}; got {self.style_normalization!r}"
            )
        if self.group_space not in GROUP_SPACES:
            raise ValueError(f"group_space must be one of {GROUP_SPACES}; got {self.group_space!r}")
        if self.encoder_input == "whitened" and self.style_normalization != "pooled":
            raise ValueError('encoder_input="whitened" needs style_normalization="pooled"')
        if self.recon_scale not in RECON_SCALES:
            raise ValueError(f"recon_scale must be one of {RECON_SCALES}; got {self.recon_scale!r}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {ACTIVATIONS}; got {self.activation!r}")
        if self.classifier_init not in CLASSIFIER_INITS:
            raise ValueError(
                f"classifier_init must be one of {CLASSIFIER_INITS}; got {self.classifier_init!r}"
            )
        for name in ("encoder_hidden", "decoder_hidden"):
            if any(h < 1 for h in getattr(self, name)):
                raise ValueError(f"{name} widths must be >= 1; got {getattr(self, name)}")
        for name in ("gumbel_temperature", "lr", "lr_decay", "whitening_eps", "classifier_scale"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"{name} must be > 0; got {getattr(self, name)}")
        if not self.lr_decay < 1:
            raise ValueError(f"lr_decay must be < 1; got {self.lr_decay}")
        for name in ("recon_weight", "ce_weight", "tolerance", "recon_floor", "interp_weight", "measure_weight",
                     "measure_transfer_weight"):
            if not float(getattr(self, name)) >= 0:
                raise ValueError(f"{name} must be >= 0; got {getattr(self, name)}")
        if self.n_label_classes is not None:
            _check_int(self.n_label_classes, "n_label_classes", 2)
        if self.batch_size is not None:
            _check_int(self.batch_size, "batch_size", 1)
        _check_int(self.max_steps, "max_steps", 1)
        _check_int(self.interp_samples, "interp_samples", 1)
        _check_int(self.measure_samples, "measure_samples", 1)
        _check_int(self.measure_every, "measure_every", 1)
        _check_int(self.patience, "patience", 1)
        _check_int(self.max_lr_drops, "max_lr_drops", 0)
        _check_int(self.n_restarts, "n_restarts", 1)
        _check_int(self.collapse_restarts, "collapse_restarts", 0)
        if self.style_centre not in STYLE_CENTRES:
            raise ValueError(f"style_centre must be one of {STYLE_CENTRES}; got {self.style_centre!r}")
        if self.collapse_start not in COLLAPSE_STARTS:
            raise ValueError(f"collapse_start must be one of {COLLAPSE_STARTS}; got {self.collapse_start!r}")
        if not isinstance(self.group_challenger, bool):
            raise ValueError(f"group_challenger must be True or False; got {self.group_challenger!r}")
        if self.num_threads is not None:
            _check_int(self.num_threads, "num_threads", 1)
        if self.task_activations is not None:
            bad = [a for a in self.task_activations if a not in ACTIVATIONS]
            if bad or len(self.task_activations) != len(self.encoder_hidden):
                raise ValueError(
                    f"task_activations needs one of {ACTIVATIONS} per hidden layer of the task encoder "
                    f"({len(self.encoder_hidden)}); got {self.task_activations}"
                )
        if self.loop not in LOOPS:
            raise ValueError(f"loop must be one of {LOOPS}; got {self.loop!r}")
        if self.loop == "reference":
            self._check_reference_loop()
        elif self.representation == "actions":
            raise ValueError('representation="actions" needs loop="reference" (PecanConfig.paper)')

    def _check_reference_loop(self) -> None:
        """loop="reference" trains one initialisation with the paper's two losses on the pooled
        input: settings that only our loop knows must be off, so a preset cannot claim them."""
        required = {
            "n_restarts": 1, "collapse_restarts": 0, "group_challenger": False, "style_normalization": "pooled",
            "recon_scale": "pooled", "interp_weight": 0.0, "measure_weight": 0.0, "encoder_input": "features",
            "classifier_init": "random", "classifier_scale": 1.0,
        }
        wrong = [f"{k}={getattr(self, k)!r} (needs {v!r})" for k, v in required.items() if getattr(self, k) != v]
        if self.batch_size is None:
            wrong.append("batch_size=None (needs a minibatch size)")
        if wrong:
            raise ValueError('loop="reference" does not support ' + "; ".join(wrong))

    @classmethod
    def paper(cls, n_tasks: int, style_dim: int, **overrides: Any) -> "PecanConfig":
        """The paper's PECAN as its reference code runs it (VT-Collab/PECAN, `carlo_study/
        train_model.py` and `models.py`; SPEC §2), trained by `train_pecan` like any config.

        Input: each trajectory's states picked at 31 indices `np.linspace(0, T - 1, 31, dtype=int)`
        (the code picks states, it does not interpolate), the 30 per-step deltas flattened, no
        scaling (`pecan.codec.ActionCodec`). Networks: task encoder in->64 ReLU->16 tanh->|T|
        with a hard Gumbel-softmax (temperature 1), style encoder in->64 tanh->16 tanh->d tanh,
        decoder (|T|+d)->16 tanh->64 tanh->in (linear output), classifier Linear(d, m) into the
        cross-entropy; every layer Xavier-uniform (gain 1), biases 0, drawn from the stream
        `torch.manual_seed(seed)` gives the code. Loop (`pecan.reference`): Adam lr 8e-4, 6000
        epochs of shuffled minibatches of 8, each step the MSE (mean) of the batch plus the
        cross-entropy over all labelled demos, equal weights; one initialisation, no early
        stopping, no task groups, no restarts, no challenger, no declared corners.

        Where the paper and the code differ the code is followed: the paper's text gives the
        reconstruction as a sum of squared errors (SPEC §2: L_trajectory = Σ ‖ξ − φ(·)‖²) and
        ReLU/Tanh layers without saying where; the code takes the mean over the batch and the
        features, and uses ReLU only in the task encoder's first layer. `overrides` replace
        fields (e.g. max_steps for smoke tests; use_labels=False is Ours-L).
        """
        base: dict[str, Any] = dict(
            seq_len=31, representation="actions", encoder_hidden=(64, 16), decoder_hidden=(16, 64),
            activation="tanh", task_activations=("relu", "tanh"), classifier_init="random", classifier_scale=1.0,
            gumbel_temperature=1.0, recon_weight=1.0, ce_weight=1.0, recon_scale="pooled", interp_weight=0.0,
            measure_weight=0.0, style_normalization="pooled", encoder_input="features", lr=8e-4, batch_size=8,
            max_steps=6000, n_restarts=1, collapse_restarts=0, group_challenger=False, loop="reference",
        )
        base.update(overrides)
        return cls(n_tasks=n_tasks, style_dim=style_dim, **base)

    def replace(self, **changes: Any) -> "PecanConfig":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (tuples become lists)."""
        out = dataclasses.asdict(self)
        out["encoder_hidden"] = list(self.encoder_hidden)
        out["decoder_hidden"] = list(self.decoder_hidden)
        if self.task_activations is not None:
            out["task_activations"] = list(self.task_activations)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "PecanConfig":
        """Inverse of `to_dict`; unknown keys raise ValueError naming them."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown PecanConfig fields: {unknown}")
        return cls(**data)


# The paper's losses and supervision (SPEC §2): plain reconstruction MSE + label cross-entropy,
# no decoder-side terms. PecanConfig(..., **PAPER_LOSSES) is the `pecan-paper` benchmark method:
# the paper's losses on *our* schedule (input, task groups, restarts, corners). The paper's method
# as its code runs it is `PecanConfig.paper` (the `paper` benchmark profile's `pecan`).
PAPER_LOSSES: dict[str, Any] = {"recon_scale": "pooled", "interp_weight": 0.0, "measure_weight": 0.0}


def _check_int(value: object, name: str, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name} must be an integer; got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}; got {value}")
