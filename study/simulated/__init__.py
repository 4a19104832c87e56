"""Simulated participants: pilot a whole study through the session engine before recruiting anyone.

- `params`: `ParticipantParams` and the named participant models (`PRESETS`).
- `clicker` (PECAN square), `slider` (robot slider), `responder` (APReL queries),
  `questionnaire` (Likert answers and the final preference from latent attitudes).
- `participant`: one participant driving a `study.engine.SessionEngine` to the end.
- `pilot`: `run_pilot(...)`; `summary`: the per-method JSON summary; `sweep`: the parameter sweep.
See docs/pilot.md.
"""

from study.simulated.params import PRESETS, ParticipantParams, preset

__all__ = ["PRESETS", "ParticipantParams", "preset"]
