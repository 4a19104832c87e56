"""`PecanConfig`: every setting of a PECAN model and of its training, with checked defaults.

The settings come in four groups: `ModelSettings` (the networks and their input), `LossSettings`
(the paper's two losses), `Additions` (what this library adds to the paper's method) and
`Optimisation` (the training schedule). Defaults follow the reference (SPEC §2) except where
docs/decisions.md records a measured reason; `PecanConfig.paper` is the paper's method as its code
runs it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

ACTIVATIONS = ("tanh", "relu", "elu")
CLASSIFIER_INITS = ("corners", "zero", "random")
REPRESENTATIONS = ("states", "deltas", "actions")
LOOPS = ("ours", "reference")
NORMALIZATIONS = ("step", "dim")
ENCODER_INPUTS = ("whitened", "features")
STYLE_NORMALIZATIONS = ("aligned", "cluster", "pooled", "both")
# Values of a field that were measured and replaced: (field, value) -> what to use instead.
RETIRED_VALUES: dict[tuple[str, str], str] = {
    ("style_normalization", "auto"): 'style_normalization="aligned" (the threshold-free rule that replaced the '
                                     '"auto" switch; docs/decisions.md)',
}
RECON_SCALES = ("pooled", "cluster")
COLLAPSE_STARTS = ("groups", "random")
GROUP_SPACES = ("states", "features")  # where pecan.clusters finds and assigns task groups

# Options measured and rejected, then removed: name -> the value every model was trained with
# unless asked otherwise. A stored config holding that value loads (the key is dropped); any
# other value is refused, since no code trains or runs it any more (docs/decisions.md).
RETIRED: dict[str, Any] = {"style_centre": "mean", "measure_transfer_weight": 1.0}


def _doc(default: Any, doc: str) -> Any:
    """A dataclass field with a default and its one- or two-line description (`metadata["doc"]`)."""
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class ModelSettings:
    """The networks and their input (SPEC §2's architecture unless the field says otherwise)."""

    seq_len: int | None = _doc(30, "Steps every trajectory is linearly resampled to inside (None: the training "
                                   "length); decoded trajectories are resampled back.")
    representation: str = _doc("states", '"states" (normalised states), "deltas" (first state + normalised '
                                         'steps) or "actions" (the reference code\'s raw deltas; loop="reference").')
    normalization: str = _doc("step", '"step": mean/std per resampled step and dimension; "dim": one mean/std '
                                      'per state dimension.')
    encoder_input: str = _doc("features", '"features": the encoders see the normalised features; "whitened": '
                                          'after regularised PCA whitening (needs style_normalization="pooled").')
    whitening_eps: float = _doc(1e-2, "Regularisation of the PCA whitening (encoder_input=\"whitened\"), > 0.")
    encoder_hidden: tuple[int, ...] = _doc((64, 16), "Hidden layer widths of the task and style encoders.")
    decoder_hidden: tuple[int, ...] = _doc((16, 64), "Hidden layer widths of the decoder.")
    activation: str = _doc("relu", 'Hidden activation: "tanh", "relu" or "elu".')
    task_activations: tuple[str, ...] | None = _doc(None, "The task encoder's activation per hidden layer (None: "
                                                          "`activation`); the reference code's is relu, tanh.")
    classifier_init: str = _doc("corners", '"corners": class c starts at the corner of {-1,1}^d the data declares '
                                           '(an addition; "random" without corners); "zero"; "random" (Xavier).')
    classifier_scale: float = _doc(8.0, "Factor the classifier's starting weights are multiplied by (every init), > 0.")
    gumbel_temperature: float = _doc(1.0, "Temperature of the straight-through Gumbel-softmax task latent, > 0.")

    def __post_init__(self) -> None:
        object.__setattr__(self, "encoder_hidden", tuple(int(h) for h in self.encoder_hidden))
        object.__setattr__(self, "decoder_hidden", tuple(int(h) for h in self.decoder_hidden))
        if self.task_activations is not None:
            object.__setattr__(self, "task_activations", tuple(str(a) for a in self.task_activations))
        if self.seq_len is not None:
            _check_int(self.seq_len, "seq_len", 2)
        _check_choice(self.representation, "representation", REPRESENTATIONS)
        _check_choice(self.normalization, "normalization", NORMALIZATIONS)
        _check_choice(self.encoder_input, "encoder_input", ENCODER_INPUTS)
        _check_choice(self.activation, "activation", ACTIVATIONS)
        _check_choice(self.classifier_init, "classifier_init", CLASSIFIER_INITS)
        for name in ("encoder_hidden", "decoder_hidden"):
            if any(h < 1 for h in getattr(self, name)):
                raise ValueError(f"{name} widths must be >= 1; got {getattr(self, name)}")
        for name in ("gumbel_temperature", "whitening_eps", "classifier_scale"):
            _check_positive(getattr(self, name), name)
        if self.task_activations is not None:
            bad = [a for a in self.task_activations if a not in ACTIVATIONS]
            if bad or len(self.task_activations) != len(self.encoder_hidden):
                raise ValueError(
                    f"task_activations needs one of {ACTIVATIONS} per hidden layer of the task encoder "
                    f"({len(self.encoder_hidden)}); got {self.task_activations}"
                )


@dataclass(frozen=True)
class LossSettings:
    """The paper's two losses (SPEC §2)."""

    recon_weight: float = _doc(1.0, "Weight of the reconstruction MSE, >= 0.")
    ce_weight: float = _doc(1.0, "Weight of the label cross-entropy, >= 0.")

    def __post_init__(self) -> None:
        for name in ("recon_weight", "ce_weight"):
            _check_non_negative(getattr(self, name), name)


@dataclass(frozen=True)
class Additions:
    """What this library adds to the paper's method; each default's evidence is in docs/decisions.md.
    `PAPER_LOSSES` switches the decoder-side terms off."""

    style_normalization: str = _doc("aligned", 'The style encoder\'s input: "pooled" (the paper), "cluster" (within task '
                                               'groups), "aligned" (so, each group\'s sign set by the labels) or "both".')
    group_space: str = _doc("states", 'Where the k-means task groups are found: "states" (state units) or '
                                      '"features" (the codec\'s standardised features).')
    recon_scale: str = _doc("cluster", 'Units of the reconstruction error: "pooled" (the paper\'s features) or '
                                       '"cluster" (divided by the demo\'s task group\'s spread per step).')
    recon_floor: float = _doc(0.1, 'Floor of recon_scale="cluster"\'s spread, as a fraction of the group\'s '
                                   'largest spread, >= 0.')
    interp_weight: float = _doc(1.0, "Weight of the latent-interpolation term (mixes of two demos of a task "
                                     "decode to the mix of their features); 0 = off, >= 0.")
    interp_samples: int = _doc(64, "Demo pairs drawn per step for the interpolation term, >= 1.")
    measure_weight: float = _doc(1e-4, "Weight of the measured-style term (`pecan.measured`; only with a "
                                       "`StyleMeasure` given to `train_pecan`), >= 0.")
    measure_samples: int = _doc(64, "Points drawn in the interface's box per measured step, >= 1.")
    measure_every: int = _doc(1, "The measured term runs every this many steps, weighted that many times "
                                 "(same mean weight, cheaper), >= 1.")
    collapse_restarts: int = _doc(8, "Extra restarts allowed, one at a time, while every restart leaves a latent "
                                     "task without a demo (merged tasks), >= 0.")
    collapse_start: str = _doc("groups", 'How those extra restarts start: "groups" (task encoder first fitted to '
                                         'trusted task groups) or "random".')
    group_challenger: bool = _doc(True, "Train one more restart held to the task groups when the winner splits "
                                        "the demos otherwise; kept if it wins on the usual terms.")

    def __post_init__(self) -> None:
        _check_retired_value("style_normalization", self.style_normalization)
        _check_choice(self.style_normalization, "style_normalization", STYLE_NORMALIZATIONS)
        _check_choice(self.group_space, "group_space", GROUP_SPACES)
        _check_choice(self.recon_scale, "recon_scale", RECON_SCALES)
        for name in ("recon_floor", "interp_weight", "measure_weight"):
            _check_non_negative(getattr(self, name), name)
        _check_int(self.interp_samples, "interp_samples", 1)
        _check_int(self.measure_samples, "measure_samples", 1)
        _check_int(self.measure_every, "measure_every", 1)
        _check_int(self.collapse_restarts, "collapse_restarts", 0)
        _check_choice(self.collapse_start, "collapse_start", COLLAPSE_STARTS)
        if not isinstance(self.group_challenger, bool):
            raise ValueError(f"group_challenger must be True or False; got {self.group_challenger!r}")


@dataclass(frozen=True)
class Optimisation:
    """The training schedule of `loop="ours"` (full-batch Adam, plateau LR drops, restarts)."""

    lr: float = _doc(3e-3, "Adam learning rate, > 0.")
    batch_size: int | None = _doc(None, "Minibatch size (None: full batch, one step = one epoch).")
    max_steps: int = _doc(1500, "Hard cap on optimiser steps per restart (epochs with loop=\"reference\").")
    patience: int = _doc(100, "Steps without a relative improvement of `tolerance` before the LR drops.")
    tolerance: float = _doc(1e-3, "Relative improvement of the training loss that counts as progress, >= 0.")
    lr_decay: float = _doc(0.3, "Factor applied to the LR at each drop, in (0, 1).")
    max_lr_drops: int = _doc(3, "Training stops after this many LR drops (the loss plateau), >= 0.")
    n_restarts: int = _doc(2, "Initialisations trained per call; the lowest final training loss wins.")

    def __post_init__(self) -> None:
        _check_positive(self.lr, "lr")
        _check_positive(self.lr_decay, "lr_decay")
        if not self.lr_decay < 1:
            raise ValueError(f"lr_decay must be < 1; got {self.lr_decay}")
        _check_non_negative(self.tolerance, "tolerance")
        if self.batch_size is not None:
            _check_int(self.batch_size, "batch_size", 1)
        _check_int(self.max_steps, "max_steps", 1)
        _check_int(self.patience, "patience", 1)
        _check_int(self.max_lr_drops, "max_lr_drops", 0)
        _check_int(self.n_restarts, "n_restarts", 1)


GROUPS: dict[str, type] = {"model": ModelSettings, "losses": LossSettings, "additions": Additions,
                           "optim": Optimisation}
# flat setting name -> its group
GROUP_OF: dict[str, str] = {f.name: g for g, cls in GROUPS.items() for f in dataclasses.fields(cls)}


@dataclass(frozen=True, init=False)
class PecanConfig:
    """Settings of a PECAN model and its training. Only `n_tasks` and `style_dim` are required.

    Ten fields: the two sizes, four groups (`model`, `losses`, `additions`, `optim`; each field's
    description is its `metadata["doc"]`, `PecanConfig.describe()` lists them all) and four settings
    of the whole run. Every grouped setting also works flat, which is how the library is used:
    `PecanConfig(n_tasks=2, style_dim=2, max_steps=5, interp_weight=0.0)` builds the groups,
    `cfg.replace(max_steps=50)` changes one, and `cfg.max_steps` reads it (a read-only property,
    not a field). A group passed whole (`model=ModelSettings(...)`) is overridden by flat names
    given with it. `to_dict()` writes the grouped form; `from_dict()` reads it and the flat form
    of files written before the groups (dropping the removed options at the value they had).
    """

    n_tasks: int = field(metadata={"doc": "Number of tasks |T| (size of the one-hot task latent), >= 1."})
    style_dim: int = field(metadata={"doc": "Dimension d of the canonical style space [-1, 1]^d, >= 1."})
    model: ModelSettings = field(default_factory=ModelSettings,
                                 metadata={"doc": "The networks and their input (`ModelSettings`)."})
    losses: LossSettings = field(default_factory=LossSettings,
                                 metadata={"doc": "The paper's reconstruction and cross-entropy weights."})
    additions: Additions = field(default_factory=Additions,
                                 metadata={"doc": "Terms and safeguards beyond the paper (`Additions`)."})
    optim: Optimisation = field(default_factory=Optimisation,
                                metadata={"doc": "The training schedule (`Optimisation`)."})
    use_labels: bool = field(default=True, metadata={"doc": "False trains without the classifier loss (the "
                                                            "Ours-L ablation)."})
    n_label_classes: int | None = field(default=None, metadata={"doc": "Number of label classes m, >= 2 (None: "
                                                                       "1 + the largest label given)."})
    loop: str = field(default="ours", metadata={"doc": '"ours" (`pecan.training`) or "reference" (the reference '
                                                       'code\'s loop, `pecan.reference`; `PecanConfig.paper`).'})
    num_threads: int | None = field(default=1, metadata={"doc": "torch intra-op threads while training (None: "
                                                                "leave torch's setting alone)."})

    def __init__(
        self,
        n_tasks: int,
        style_dim: int,
        model: ModelSettings | None = None,
        losses: LossSettings | None = None,
        additions: Additions | None = None,
        optim: Optimisation | None = None,
        use_labels: bool = True,
        n_label_classes: int | None = None,
        loop: str = "ours",
        num_threads: int | None = 1,
        **settings: Any,
    ) -> None:
        given = {"model": model, "losses": losses, "additions": additions, "optim": optim}
        groups: dict[str, Any] = {}
        for name, cls in GROUPS.items():
            value = given[name]
            if value is None:
                value = cls()
            elif not isinstance(value, cls):
                raise TypeError(f"PecanConfig's {name} must be of type {cls.__name__}; got {type(value).__name__}")
            groups[name] = value
        changes: dict[str, dict[str, Any]] = {}
        for name, value in settings.items():
            if name in RETIRED:
                raise TypeError(f"PecanConfig has no setting {name!r}: it was measured, rejected and removed "
                                "(docs/decisions.md)")
            if name not in GROUP_OF:
                raise TypeError(f"PecanConfig got an unexpected setting {name!r}")
            changes.setdefault(GROUP_OF[name], {})[name] = value
        for name, group_changes in changes.items():
            groups[name] = dataclasses.replace(groups[name], **group_changes)
        top = dict(n_tasks=n_tasks, style_dim=style_dim, use_labels=use_labels, n_label_classes=n_label_classes,
                   loop=loop, num_threads=num_threads, **groups)
        for name, value in top.items():
            object.__setattr__(self, name, value)
        self.__post_init__()

    def __post_init__(self) -> None:
        _check_int(self.n_tasks, "n_tasks", 1)
        _check_int(self.style_dim, "style_dim", 1)
        if self.n_label_classes is not None:
            _check_int(self.n_label_classes, "n_label_classes", 2)
        if self.num_threads is not None:
            _check_int(self.num_threads, "num_threads", 1)
        if self.encoder_input == "whitened" and self.style_normalization != "pooled":
            raise ValueError('encoder_input="whitened" needs style_normalization="pooled"')
        _check_choice(self.loop, "loop", LOOPS)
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
        settings by their flat names (e.g. max_steps for smoke tests; use_labels=False is Ours-L).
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
        """A copy with some settings changed, by flat name or whole group (validated again)."""
        current = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        top = {k: changes.pop(k) for k in list(changes) if k in current}  # groups and whole-run settings
        current.update(top)
        return PecanConfig(**current, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict in the grouped form (tuples become lists)."""
        return _jsonable(dataclasses.asdict(self))

    def flat_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict with every setting at the top level (the form files had before the
        groups); what `canonical_dict` turns any stored config into, for comparisons."""
        return canonical_dict(self.to_dict())

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "PecanConfig":
        """Inverse of `to_dict`, also reading the flat form; unknown keys raise ValueError naming
        them, a removed option at another value than it had raises ValueError saying what to do."""
        return cls(**canonical_dict(data))

    @classmethod
    def describe(cls) -> str:
        """Every setting, group by group, with its default and description (one line each)."""
        lines = []
        for f in dataclasses.fields(cls):
            if f.name in GROUPS:
                lines.append(f"{f.name} ({GROUPS[f.name].__name__}): {f.metadata['doc']}")
                lines += [f"    {g.name} = {g.default!r}: {g.metadata['doc']}" for g in dataclasses.fields(GROUPS[f.name])]
            else:
                default = "required" if f.default is dataclasses.MISSING else repr(f.default)
                lines.append(f"{f.name} = {default}: {f.metadata['doc']}")
        return "\n".join(lines)


def _settings_property(group: str, name: str, doc: str) -> property:
    return property(lambda self: getattr(getattr(self, group), name), doc=doc)


for _name, _group in GROUP_OF.items():  # cfg.max_steps reads cfg.optim.max_steps
    _meta = next(f for f in dataclasses.fields(GROUPS[_group]) if f.name == _name).metadata
    setattr(PecanConfig, _name, _settings_property(_group, _name, _meta["doc"]))


def canonical_dict(data: dict[str, Any]) -> dict[str, Any]:
    """A stored config (grouped, flat, or mixed) as one flat dict of today's setting names.

    The options in `RETIRED` are dropped when they hold the value every model had before their
    removal; any other value raises ValueError naming the option, its value and what to do.
    Unknown names raise ValueError naming them. Missing names stay missing (no default is filled
    in, so callers that compare configs see what was recorded)."""
    if not isinstance(data, dict):
        raise ValueError(f"a PecanConfig dict must be a dict; got {type(data).__name__}")
    flat: dict[str, Any] = {}
    unknown: list[str] = []
    for key, value in data.items():
        if key in GROUPS and isinstance(value, dict):
            for name, setting in value.items():
                if GROUP_OF.get(name) != key:
                    unknown.append(f"{key}.{name}")
                flat[name] = setting
        else:
            flat[key] = value
    for name, old in RETIRED.items():
        value = flat.pop(name, old)
        if value != old:
            raise ValueError(
                f"this config sets {name}={value!r}: retrain; this option was removed (measured and rejected; "
                f"only {name}={old!r} can still be read), see docs/decisions.md"
            )
    top = {f.name for f in dataclasses.fields(PecanConfig)} - set(GROUPS)
    unknown += sorted(k for k in flat if k not in top and k not in GROUP_OF)
    if unknown:
        raise ValueError(f"unknown PecanConfig fields: {unknown}")
    return flat


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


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


def _check_retired_value(name: str, value: object) -> None:
    """ValueError naming the replacement when `value` of field `name` is in RETIRED_VALUES."""
    if isinstance(value, str) and (name, value) in RETIRED_VALUES:
        raise ValueError(f"{name}={value!r} was retired; use {RETIRED_VALUES[(name, value)]}")


def _check_choice(value: object, name: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}; got {value!r}")


def _check_positive(value: Any, name: str) -> None:
    if not float(value) > 0:
        raise ValueError(f"{name} must be > 0; got {value}")


def _check_non_negative(value: Any, name: str) -> None:
    if not float(value) >= 0:
        raise ValueError(f"{name} must be >= 0; got {value}")
