"""The measured-style term: what a participant sees, measured on decoded trajectories in training.

PECAN's own losses never look at the style of a decoded trajectory, so nothing asks one latent
point to give the same style in every task. When an environment can measure a style from states
with a differentiable function (driving: the auto car's maximum speed and minimum bumper gap), it
can pass a `StyleMeasure` to `train_pecan`; the training loss then adds, weighted by
`PecanConfig.measure_weight`:

- **demo transfer**: every demonstration's style code, decoded in every task group, must have the
  demonstration's own measured style (gradient reaches the style encoder, so demos of one style
  in different tasks are pulled to one code);
- **agreement**: points drawn uniformly in the box of the labelled demos' codes (the box the
  interface's square is mapped onto), decoded in every task group, must measure alike;
- **range**: those decoded styles must stay inside the range the demonstrations span.

Each is a mean of squared differences in units of `StyleMeasure.scale` (e.g. the study's
tolerance per style dimension), the three weighted alike (a heavier demo-transfer part was measured
and rejected: docs/decisions.md). The measure is information the paper's PECAN is not given (it is
an environment's feature function, as APReL's features are); models trained without one are
unchanged, and `pecan-paper` keeps the paper's losses.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

MeasureFn = Callable[[torch.Tensor, Any], torch.Tensor]


@dataclass(frozen=True)
class StyleMeasure:
    """A differentiable style measure for the training term of this module.

    fn(states, context) -> styles: states a float tensor (B, T, D) in the caller's units at the
      training trajectories' length T (as `PecanModel.decode` returns them), context the entry of
      `context` of the demonstration whose latent task the rows are decoded in; returns (B, d)
      styles in the measure's units. It must be differentiable in `states` (torch operations).
    context: one value per training trajectory, handed to `fn` (e.g. the environment's task name,
      which fixes the geometry the measure needs); it is never used to train the task encoder.
    scale: (d,) positive numbers in the style's units; differences are divided by them.
    steps: the number of time steps `fn` is given (the decoded trajectory linearly resampled
      over the same duration; fewer steps make the term cheaper); None: the training length.
    same_in_every_context: True when `fn` does not depend on the context (the robot's distance to
      the user): the rows of every task group are then measured in one call.
    """

    fn: MeasureFn
    context: Sequence[Any]
    scale: Sequence[float]
    steps: int | None = None
    same_in_every_context: bool = False

    def checked_scale(self, style_dim: int) -> torch.Tensor:
        """`scale` as a (style_dim,) tensor; ValueError when it has another length or is not > 0."""
        arr = np.asarray(self.scale, dtype=np.float64).reshape(-1)
        if arr.shape != (style_dim,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ValueError(
                f"StyleMeasure.scale needs {style_dim} finite positive entries (one per style "
                f"dimension); got {list(self.scale)}"
            )
        return torch.as_tensor(arr, dtype=torch.float32)


def measure_all(measure: StyleMeasure, states: torch.Tensor, contexts: Sequence[Any]) -> torch.Tensor:
    """Measure rows of `states` (B, T, D), row b with `contexts[b]`: one call per distinct context."""
    keys = list(dict.fromkeys(contexts))
    if len(keys) == 1:
        return measure.fn(states, keys[0])
    rows = [[b for b, c in enumerate(contexts) if c == key] for key in keys]
    parts = torch.cat([measure.fn(states[r], key) for r, key in zip(rows, keys)])
    order = torch.as_tensor(np.argsort(np.concatenate(rows), kind="stable"))
    return parts[order]


def measured_term(
    decode_states: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    codes: torch.Tensor,
    onehots: torch.Tensor,
    group_rows: Sequence[np.ndarray],
    demo_styles: torch.Tensor,
    labelled: torch.Tensor,
    measure: StyleMeasure,
    scale: torch.Tensor,
    low: torch.Tensor,
    high: torch.Tensor,
    n_samples: int,
    generator: torch.Generator,
) -> torch.Tensor:
    """demo transfer + agreement + range (see the module docstring), each in
    units of `scale`.

    decode_states(onehot (B, K), z (B, d)) -> states (B, T, D); codes (N, d) the demos' style
    codes (with gradient); onehots (N, K) their latent tasks; group_rows the demo indices of each
    task group (at least one demo each); demo_styles (N, d) the demos' measured styles; labelled
    (N,) bool, the demos whose codes span the box; low/high (d,) the demonstrated style range.
    """
    n = codes.shape[0]
    reps = [int(rows[torch.randint(len(rows), (1,), generator=generator)]) for rows in group_rows]
    with torch.no_grad():  # the interface's box: the labelled demos' codes
        box = codes[labelled] if bool(labelled.any()) else codes
        lo_z, hi_z = box.min(dim=0).values, box.max(dim=0).values
    z = lo_z + torch.rand((n_samples, codes.shape[1]), generator=generator) * (hi_z - lo_z)
    # One decoder pass: in every group's latent task, the demos' codes and the sampled points.
    block = torch.cat([codes, z])
    states = decode_states(torch.cat([onehots[g].expand(n + n_samples, -1) for g in reps]),
                           torch.cat([block] * len(reps)))
    size = n + n_samples
    if measure.same_in_every_context:
        everything = measure.fn(states, measure.context[reps[0]]) / scale
        per_group = [everything[k * size:(k + 1) * size] for k in range(len(reps))]
    else:
        per_group = [measure.fn(states[k * size:(k + 1) * size], measure.context[g]) / scale
                     for k, g in enumerate(reps)]
    # Demo transfer: each code decoded in every group's latent task gives its demo's style.
    target = demo_styles / scale
    transfer = sum(torch.mean((styles[:n] - target) ** 2) for styles in per_group) / len(reps)
    # Agreement and range on the points spread over the interface's box.
    stacked = torch.stack([styles[n:] for styles in per_group])  # (G, B, d)
    agreement = torch.mean((stacked - stacked.mean(dim=0, keepdim=True)) ** 2) if len(reps) > 1 else torch.zeros(())
    lo, hi = low / scale, high / scale
    out_of_range = torch.mean(torch.relu(stacked - hi) ** 2 + torch.relu(lo - stacked) ** 2)
    return transfer + agreement + out_of_range
