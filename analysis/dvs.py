"""Per-participant dependent variables from blocks, targets and attempts (SPEC §6).

Per target of a test block: Attempts = number of real attempts (clicks, slider executions or
query answers), Sim attempts = number of simulation previews, Style error and Task error of the
last real attempt, success = the target ended 'succeeded'. Each DV is then averaged over a
participant's targets with one method, giving one value per (session, method).

Style error per dimension (studies with a second style dimension, i.e. driving): the last real
attempt's |achieved style − target style| in each dimension in its own unit (km/h, ft), averaged
over the tasks the attempt was measured in (`attempt_outcomes`), beside the combined Euclidean
figure. The period of a method is its 1-based position in the participant's order (the block's
`position` + 1). A target is at the cap when it ended `exhausted` (attempt limit reached without
success): its attempt count is right-censored.
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

# (column, label) in report order
DVS: tuple[tuple[str, str], ...] = (
    ("attempts", "Attempts per target"),
    ("sim_attempts", "Sim attempts per target"),
    ("style_error", "Style error (last attempt)"),
    ("style_error_1", "Style error, dimension 1 (last attempt)"),
    ("style_error_2", "Style error, dimension 2 (last attempt)"),
    ("task_error", "Task error (last attempt)"),
    ("success", "Success rate"),
)


@dataclass(frozen=True)
class ParticipantDVs:
    """One row per (session, method) with the DV columns; `open_targets` were excluded."""

    values: pd.DataFrame  # session_id, method, n_targets, period, and each DV column
    open_targets: int
    any_previews: bool
    targets: pd.DataFrame  # the finished targets, one row each (see `target_table`)


def target_table(tables: dict[str, pd.DataFrame], session_ids: list[int]) -> pd.DataFrame:
    """Test-block targets of `session_ids` with their per-target DVs (open targets included)."""
    blocks = tables["blocks"]
    blocks = blocks[(blocks["kind"] == "test") & blocks["session_id"].isin(session_ids)].copy()
    blocks["period"] = pd.to_numeric(blocks["position"], errors="coerce").astype(float) + 1
    targets = tables["targets"].merge(
        blocks[["id", "session_id", "method", "period"]].rename(columns={"id": "block_id"}),
        on="block_id",
    )
    targets = targets.rename(columns={"id": "target_id"})
    attempts = tables["attempts"]
    attempts = attempts[attempts["target_id"].isin(targets["target_id"])]
    is_real = attempts["is_real"].fillna(True).astype(bool)
    real = attempts[is_real.to_numpy()]
    counts = real.groupby("target_id").size().rename("attempts")
    previews = attempts[~is_real.to_numpy()].groupby("target_id").size().rename("sim_attempts")
    last = (
        real.sort_values(["target_id", "number"])
        .groupby("target_id")
        .tail(1)
        .set_index("target_id")[["id", "style_error", "task_error"]]
        .rename(columns={"id": "last_attempt_id"})
    )
    keep = ["target_id", "session_id", "method", "period", "index", "status", "attempt_limit",
            "target_style_1", "target_style_2"]
    out = targets[keep].set_index("target_id")
    out = out.join(counts).join(previews).join(last)
    out = out.join(_dimension_errors(tables["attempt_outcomes"], out))
    out["attempts"] = out["attempts"].fillna(0).astype(float)
    out["sim_attempts"] = out["sim_attempts"].fillna(0).astype(float)
    out["style_error"] = pd.to_numeric(out["style_error"], errors="coerce").astype(float)
    out["task_error"] = pd.to_numeric(out["task_error"], errors="coerce").astype(float)
    out["success"] = (out["status"] == "succeeded").astype(float)
    out["at_cap"] = (out["status"] == "exhausted").to_numpy()
    return out.reset_index().sort_values(["session_id", "method", "index"]).reset_index(drop=True)


def _dimension_errors(outcomes: pd.DataFrame, targets: pd.DataFrame) -> pd.DataFrame:
    """Per target: mean over tasks of |achieved − target| per style dimension, last real attempt."""
    last = targets[["last_attempt_id", "target_style_1", "target_style_2"]].dropna(
        subset=["last_attempt_id"]
    )
    last = last.reset_index().rename(columns={"last_attempt_id": "attempt_id"})
    rows = outcomes.merge(last, on="attempt_id")
    empty = pd.DataFrame(columns=["style_error_1", "style_error_2"], dtype=float)
    if rows.empty:
        return empty
    for k in (1, 2):
        achieved = pd.to_numeric(rows[f"achieved_style_{k}"], errors="coerce").astype(float)
        target = pd.to_numeric(rows[f"target_style_{k}"], errors="coerce").astype(float)
        rows[f"style_error_{k}"] = (achieved - target).abs()
    return rows.groupby("target_id")[["style_error_1", "style_error_2"]].mean()


def participant_dvs(tables: dict[str, pd.DataFrame], session_ids: list[int]) -> ParticipantDVs:
    """Per (session, method) means of every DV over that participant's finished targets."""
    per_target = target_table(tables, session_ids)
    finished = per_target[per_target["status"] != "open"]
    columns = [c for c, _ in DVS]
    grouped = finished.groupby(["session_id", "method"], sort=True)
    values = grouped[columns].mean()
    values.insert(0, "period", grouped["period"].first())
    values.insert(0, "n_targets", grouped.size())
    return ParticipantDVs(
        values=values.reset_index(),
        open_targets=int((per_target["status"] == "open").sum()),
        any_previews=bool(finished["sim_attempts"].sum() > 0),
        targets=finished.reset_index(drop=True),
    )
