"""Parameters of the simulated participants, and the named presets the CLI accepts.

Every distance in here is in *normalised style units*: each style dimension divided by the width of
its range (driving: speed / 60 km/h, gap / 20 ft; robot: distance / the task's range in cm), so one
number means the same for km/h, ft and cm.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping


@dataclass(frozen=True)
class ParticipantParams:
    """How a simulated participant perceives, acts and answers.

    perception_noise: sd of the Gaussian noise on every style the participant observes (normalised
      units; 0.05 = 3 km/h, 1 ft, or 5 % of the robot range).
    click_noise: sd of the motor noise on each click / slider position (canonical-space units, the
      square and slider span [-1, 1]).
    lengthscale: how far (canonical-space units) one observation informs the participant's
      picture of the space (RBF lengthscale of its internal model).
    memory: keep observations across targets (True) or only the corners and the current target's
      attempts (False).
    transfer_noise: the slider user's extra sd (normalised) on observations made in *another* task:
      how much it trusts that the slider means the same in every task.
    max_previews: at most this many simulation previews per robot target before executing.
    practice_attempts: actions spent on the practice targets before the experimenter ends practice
      (`skip_practice()`); 0 skips it at once. Practice clicks stay in the clicker's memory.
    rationality: APReL responder's softmax inverse temperature β, per normalised unit of distance
      (P(A) = exp(-β d_A) / (exp(-β d_A) + exp(-β d_B))).
    attitude_sd: sd of a participant's latent attitude per method around its performance-driven mean
      (Likert points).
    item_noise: sd of the per-item noise on the 7-point answers (Likert points).
    """

    perception_noise: float = 0.04
    click_noise: float = 0.02
    lengthscale: float = 0.35
    memory: bool = True
    transfer_noise: float = 0.05
    max_previews: int = 4
    practice_attempts: int = 0
    rationality: float = 10.0
    attitude_sd: float = 0.8
    item_noise: float = 1.0

    def __post_init__(self) -> None:
        for name in ("perception_noise", "click_noise", "transfer_noise", "attitude_sd", "item_noise"):
            _check(name, getattr(self, name), minimum=0.0)
        for name in ("lengthscale", "rationality"):
            _check(name, getattr(self, name), minimum=0.0, strict=True)
        for name in ("max_previews", "practice_attempts"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"participant parameter {name} must be an integer >= 0, got {v!r}")
        if not isinstance(self.memory, bool):
            raise ValueError(f"participant parameter memory must be true or false, got {self.memory!r}")

    def replace(self, **changes: Any) -> "ParticipantParams":
        """A copy with `changes` (validated; unknown names raise ValueError)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"unknown participant parameter(s): {', '.join(sorted(unknown))}")
        return dataclasses.replace(self, **changes)


def _check(name: str, value: Any, minimum: float, strict: bool = False) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (value > minimum if strict else value >= minimum)
    if not ok:
        rel = ">" if strict else ">="
        raise ValueError(f"participant parameter {name} must be a finite number {rel} {minimum}, got {value!r}")


# Named participant models (`--participant-model`). "typical" is the default.
PRESETS: Mapping[str, ParticipantParams] = {
    "typical": ParticipantParams(),
    "careful": ParticipantParams(perception_noise=0.02, click_noise=0.01, rationality=20.0, max_previews=6),
    "sloppy": ParticipantParams(perception_noise=0.08, click_noise=0.05, rationality=4.0, max_previews=2),
    "forgetful": ParticipantParams(memory=False),
}


def preset(name: str) -> ParticipantParams:
    """The preset `name`; ValueError listing the valid names if unknown."""
    if name not in PRESETS:
        raise ValueError(f"unknown participant model {name!r}; valid models: {', '.join(PRESETS)}")
    return PRESETS[name]
