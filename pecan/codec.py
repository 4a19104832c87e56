"""`TrajectoryCodec`: states (N, T, D) <-> the flat, normalised network features (N, L*D).

Encoding resamples every trajectory linearly in time to L = `seq_len` steps, optionally turns it
into the reference's delta form (first state, then per-step differences), standardises each row
group and state dimension with statistics fitted on the training set, and flattens. Decoding
inverts every step and resamples back to `out_len` (the training length), so decoded trajectories
are states in the caller's units and length.

Trajectories of different lengths are accepted as a sequence of (T_i, D) arrays; each is resampled
to L. If the training trajectories have different lengths, `out_len` is L.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .config import NORMALIZATIONS, REPRESENTATIONS
from .preprocessing import Normalizer, interpolation_matrix, validate_trajectories

# A normalisation group's std is floored at this fraction of its dimension's overall spread, so
# (nearly) constant features are not blown up: per dimension ("dim") and per step ("step").
_REL_STD_FLOOR = 1e-3
_STEP_STD_FLOOR = 0.01



def as_resampled(trajectories: object, length: int, name: str = "trajectories") -> tuple[np.ndarray, list[int]]:
    """Validate an array (N, T, D) or a sequence of (T_i, D) arrays; resample all to `length`.

    Returns the (N, length, D) float64 array and the original lengths.
    """
    if isinstance(trajectories, np.ndarray) or not isinstance(trajectories, Sequence):
        arr = validate_trajectories(trajectories, name)
        w = interpolation_matrix(arr.shape[1], length)
        return np.einsum("lt,ntd->nld", w, arr), [arr.shape[1]] * arr.shape[0]
    if len(trajectories) == 0:
        raise ValueError(f"{name} is empty")
    out, lengths, dims = [], [], set()
    for i, traj in enumerate(trajectories):
        one = validate_trajectories(traj, f"{name}[{i}]")
        if one.shape[0] != 1:
            raise ValueError(f"{name}[{i}] must be one (T, D) trajectory; got shape {np.shape(traj)}")
        dims.add(one.shape[2])
        lengths.append(one.shape[1])
        out.append(interpolation_matrix(one.shape[1], length) @ one[0])
    if len(dims) != 1:
        raise ValueError(f"{name} have different state dimensions {sorted(dims)}")
    return np.stack(out), lengths


@dataclass(frozen=True)
class TrajectoryCodec:
    """Fitted mapping between state trajectories and network features (see module docstring)."""

    representation: str
    seq_len: int
    out_len: int
    state_dim: int
    mean: np.ndarray  # (seq_len, state_dim)
    std: np.ndarray  # (seq_len, state_dim)
    normalization: str = "dim"
    _w_out: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.representation not in REPRESENTATIONS:
            raise ValueError(f"representation must be one of {REPRESENTATIONS}; got {self.representation!r}")
        shape = (self.seq_len, self.state_dim)
        for name in ("mean", "std"):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.shape != shape:
                raise ValueError(f"codec {name} has shape {arr.shape}, expected {shape}")
            object.__setattr__(self, name, arr)
        if not (np.all(np.isfinite(self.mean)) and np.all(self.std > 0)):
            raise ValueError("codec statistics must be finite with std > 0")
        object.__setattr__(self, "_w_out", interpolation_matrix(self.seq_len, self.out_len))

    @property
    def n_features(self) -> int:
        return self.seq_len * self.state_dim

    @classmethod
    def fit(
        cls, trajectories: object, seq_len: int | None, representation: str, normalization: str = "step"
    ) -> "TrajectoryCodec":
        """Fit the normalisation on training trajectories (array (N, T, D) or list of (T_i, D)).

        normalization "dim": one mean/std per state dimension (over all steps; for deltas, one for
        the first state and one for the differences). "step": one mean/std per resampled step and
        dimension, so differences between demonstrations weigh the same at every step; a step's
        std is floored at 1% of the largest per-step std of its dimension (near-constant steps,
        such as a shared start state, are not blown up).
        """
        if isinstance(trajectories, np.ndarray) or not isinstance(trajectories, Sequence):
            first_len = validate_trajectories(trajectories).shape[1]
        else:
            first_len = None
        length = seq_len if seq_len is not None else first_len
        if length is None:
            raise ValueError("seq_len=None needs trajectories of one length (an (N, T, D) array)")
        resampled, lengths = as_resampled(trajectories, length)
        out_len = lengths[0] if len(set(lengths)) == 1 else length
        d = resampled.shape[2]
        if representation not in REPRESENTATIONS:
            raise ValueError(f"representation must be one of {REPRESENTATIONS}; got {representation!r}")
        if representation == "actions":
            raise ValueError('representation="actions" is fitted by ActionCodec.fit (the reference loop)')
        rep = _to_deltas(resampled) if representation == "deltas" else resampled
        if normalization == "step":
            groups = [slice(i, i + 1) for i in range(length)]
        elif normalization == "dim":
            groups = [slice(0, 1), slice(1, length)] if representation == "deltas" else [slice(0, length)]
        else:
            raise ValueError(f"normalization must be one of {NORMALIZATIONS}; got {normalization!r}")
        if normalization == "dim":  # floor: a fraction of the dimension's spread over everything
            state_floor = _REL_STD_FLOOR * resampled.reshape(-1, d).std(axis=0)
            delta_floor = _REL_STD_FLOOR * rep[:, 1:].reshape(-1, d).std(axis=0)
        else:  # floor: a fraction of the dimension's largest between-demonstration spread at a step
            state_floor = _STEP_STD_FLOOR * rep[:, :1].std(axis=0).max(axis=0)
            delta_floor = _STEP_STD_FLOOR * rep[:, 1:].std(axis=0).max(axis=0) if length > 1 else state_floor
            if representation == "states":
                state_floor = delta_floor = _STEP_STD_FLOOR * rep.std(axis=0).max(axis=0)
        state_floor, delta_floor = np.maximum(state_floor, 1e-8), np.maximum(delta_floor, 1e-8)
        mean, std = np.empty((length, d)), np.empty((length, d))
        for g in groups:
            is_delta = representation == "deltas" and g.start > 0
            norm = Normalizer.fit(rep[:, g], min_std=delta_floor if is_delta else state_floor)
            mean[g], std[g] = norm.mean, norm.std
        return cls(representation, int(length), int(out_len), int(d), mean, std, normalization)

    def features(self, trajectories: object, name: str = "trajectories") -> np.ndarray:
        """States -> (N, seq_len * state_dim) float32 features."""
        resampled, _ = as_resampled(trajectories, self.seq_len, name)
        if resampled.shape[2] != self.state_dim:
            raise ValueError(
                f"{name} have {resampled.shape[2]} state dimensions; the model was trained on "
                f"{self.state_dim}"
            )
        rep = _to_deltas(resampled) if self.representation == "deltas" else resampled
        return ((rep - self.mean) / self.std).reshape(len(rep), -1).astype(np.float32)

    def states(self, features: np.ndarray) -> np.ndarray:
        """(..., seq_len * state_dim) features -> (..., out_len, state_dim) states (float64)."""
        feats = np.asarray(features, dtype=np.float64)
        rep = feats.reshape(*feats.shape[:-1], self.seq_len, self.state_dim) * self.std + self.mean
        if self.representation == "deltas":
            rep = np.cumsum(rep, axis=-2)
        if self.out_len == self.seq_len:
            return rep
        return np.einsum("ol,...ld->...od", self._w_out, rep)

    def states_torch(self, features: "torch.Tensor", resample: bool = True) -> "torch.Tensor":
        """`states` in torch, differentiable: (B, seq_len * state_dim) -> (B, out_len, state_dim)
        (or (B, seq_len, state_dim) with `resample=False`)."""
        import torch

        std = torch.as_tensor(self.std, dtype=features.dtype)
        mean = torch.as_tensor(self.mean, dtype=features.dtype)
        rep = features.reshape(*features.shape[:-1], self.seq_len, self.state_dim) * std + mean
        if self.representation == "deltas":
            rep = torch.cumsum(rep, dim=-2)
        if self.out_len == self.seq_len or not resample:
            return rep
        return torch.einsum("ol,...ld->...od", torch.as_tensor(self._w_out, dtype=features.dtype), rep)

    def to_dict(self) -> dict[str, Any]:
        return {
            "representation": self.representation,
            "seq_len": self.seq_len,
            "out_len": self.out_len,
            "state_dim": self.state_dim,
            "mean": self.mean.tolist(),
            "std": self.std.tolist(),
            "normalization": self.normalization,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "TrajectoryCodec":
        """Inverse of `to_dict` (an `ActionCodec`'s dict gives an `ActionCodec`)."""
        if data.get("representation") == "actions":
            return ActionCodec.from_dict(data)  # type: ignore[return-value]
        return cls(
            representation=str(data["representation"]),
            seq_len=int(data["seq_len"]),
            out_len=int(data["out_len"]),
            state_dim=int(data["state_dim"]),
            mean=np.asarray(data["mean"], dtype=np.float64),
            std=np.asarray(data["std"], dtype=np.float64),
            normalization=str(data.get("normalization", "dim")),
        )

    @classmethod
    def from_legacy_dict(cls, data: dict[str, Any]) -> "TrajectoryCodec":
        """The codec of a baseline checkpoint written before the shared stack (its own codec:
        `n_steps`, `input_length`, `state_dim`, a normaliser of one mean/std per state dimension,
        or per step and dimension with `per_step`), as the same mapping of states to features."""
        n_steps, state_dim = int(data["n_steps"]), int(data["state_dim"])
        per_step = bool(data.get("per_step", False))
        mean = np.asarray(data["normalizer"]["mean"], dtype=np.float64)
        std = np.asarray(data["normalizer"]["std"], dtype=np.float64)
        shape = (n_steps, state_dim)
        if per_step:
            mean, std = mean.reshape(shape), std.reshape(shape)
        else:
            mean, std = np.broadcast_to(mean, shape).copy(), np.broadcast_to(std, shape).copy()
        return cls("states", n_steps, int(data["input_length"]), state_dim, mean, std,
                   "step" if per_step else "dim")


def _to_deltas(states: np.ndarray) -> np.ndarray:
    """(N, L, D) states -> first state followed by the L-1 per-step differences."""
    return np.concatenate([states[:, :1], np.diff(states, axis=1)], axis=1)


def pick_indices(length: int, n_states: int) -> np.ndarray:
    """The reference code's resampling: the states at `np.linspace(0, length - 1, n_states,
    dtype=int)` (positions truncated to integers, so states are picked, never interpolated)."""
    return np.linspace(0, length - 1, num=n_states, dtype=int)


@dataclass(frozen=True)
class ActionCodec:
    """The reference code's input (VT-Collab/PECAN `carlo_study/train_model.py`): every trajectory's
    states picked at `seq_len` indices (`pick_indices`), the `seq_len - 1` per-step differences
    flattened, no scaling. Features are (N, (seq_len - 1) * state_dim) float32.

    Decoding needs a start state (the deltas hold none): `states(features, starts)` adds the
    cumulative sum of the deltas to `starts` (default `start`, the training set's mean first
    state), then resamples the `seq_len` states to `out_len` by linear interpolation between the
    picked positions. The reference rebuilds states from its task's start state the same way.
    Trajectories are picked on their own length (the reference first pads shorter demos with their
    last state to the longest one: the same for demonstrations of one length).
    """

    seq_len: int
    out_len: int
    state_dim: int
    start: np.ndarray  # (state_dim,)
    representation: str = "actions"
    _w_out: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", np.asarray(self.start, dtype=np.float64).reshape(self.state_dim))
        if self.seq_len < 2 or self.out_len < 1:
            raise ValueError(f"ActionCodec needs seq_len >= 2 and out_len >= 1; got {self.seq_len}, {self.out_len}")
        picked = pick_indices(self.out_len, self.seq_len).astype(np.float64)
        eye = np.eye(self.seq_len)
        w = np.stack([np.interp(np.arange(self.out_len, dtype=np.float64), picked, eye[j])
                      for j in range(self.seq_len)], axis=1)
        object.__setattr__(self, "_w_out", w)

    @property
    def n_features(self) -> int:
        return (self.seq_len - 1) * self.state_dim

    @classmethod
    def fit(cls, trajectories: object, seq_len: int) -> "ActionCodec":
        """Lengths and mean first state of the training trajectories (nothing is scaled)."""
        states, lengths = _picked(trajectories, seq_len)
        out_len = lengths[0] if len(set(lengths)) == 1 else seq_len
        return cls(int(seq_len), int(out_len), int(states.shape[2]), states[:, 0].mean(axis=0))

    def first_states(self, trajectories: object) -> np.ndarray:
        """(N, state_dim) first state of each trajectory."""
        return _picked(trajectories, self.seq_len)[0][:, 0]

    def features(self, trajectories: object, name: str = "trajectories") -> np.ndarray:
        """States -> (N, (seq_len - 1) * state_dim) float32 per-step deltas."""
        states, _ = _picked(trajectories, self.seq_len, name)
        if states.shape[2] != self.state_dim:
            raise ValueError(
                f"{name} have {states.shape[2]} state dimensions; the model was trained on {self.state_dim}"
            )
        return np.diff(states, axis=1).reshape(len(states), -1).astype(np.float32)

    def states(self, features: np.ndarray, starts: np.ndarray | None = None) -> np.ndarray:
        """(..., n_features) deltas -> (..., out_len, state_dim) states from `starts` (broadcast to
        (..., state_dim); default `start`)."""
        feats = np.asarray(features, dtype=np.float64)
        deltas = feats.reshape(*feats.shape[:-1], self.seq_len - 1, self.state_dim)
        first = np.broadcast_to(self.start if starts is None else np.asarray(starts, dtype=np.float64),
                                (*feats.shape[:-1], self.state_dim))
        rep = np.concatenate([first[..., None, :], first[..., None, :] + np.cumsum(deltas, axis=-2)], axis=-2)
        if self.out_len == self.seq_len:
            return rep
        return np.einsum("ol,...ld->...od", self._w_out, rep)

    def states_torch(self, features: "torch.Tensor", resample: bool = True) -> "torch.Tensor":
        raise NotImplementedError("the reference input has no differentiable state decoding (no measured term)")

    def to_dict(self) -> dict[str, Any]:
        return {"representation": "actions", "seq_len": self.seq_len, "out_len": self.out_len,
                "state_dim": self.state_dim, "start": self.start.tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "ActionCodec":
        return cls(int(data["seq_len"]), int(data["out_len"]), int(data["state_dim"]),
                   np.asarray(data["start"], dtype=np.float64))


def _picked(trajectories: object, n_states: int, name: str = "trajectories") -> tuple[np.ndarray, list[int]]:
    """(N, n_states, D) states picked by `pick_indices` from an array or a list of (T_i, D)."""
    if isinstance(trajectories, np.ndarray) or not isinstance(trajectories, Sequence):
        arr = validate_trajectories(trajectories, name)
        return arr[:, pick_indices(arr.shape[1], n_states)], [arr.shape[1]] * arr.shape[0]
    if len(trajectories) == 0:
        raise ValueError(f"{name} is empty")
    out, lengths = [], []
    for i, traj in enumerate(trajectories):
        one = validate_trajectories(traj, f"{name}[{i}]")[0]
        lengths.append(one.shape[0])
        out.append(one[pick_indices(one.shape[0], n_states)])
    if len({o.shape[1] for o in out}) != 1:
        raise ValueError(f"{name} have different state dimensions")
    return np.stack(out), lengths
