"""Per-participant dependent variables from blocks, targets and attempts (SPEC §6).

Per target of a test block: Attempts = number of real attempts (clicks, slider executions or
query answers), Sim attempts = number of simulation previews, Style error and Task error of the
last real attempt, success = the target ended 'succeeded'. Each DV is then averaged over a
participant's targets with one method, giving one value per (session, method).
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

# (column, label) in report order
DVS: tuple[tuple[str, str], ...] = (
    ("attempts", "Attempts per target"),
    ("sim_attempts", "Sim attempts per target"),
    ("style_error", "Style error (last attempt)"),
    ("task_error", "Task error (last attempt)"),
    ("success", "Success rate"),
)


@dataclass(frozen=True)
class ParticipantDVs:
    """One row per (session, method) with the DV columns; `open_targets` were excluded."""

    values: pd.DataFrame  # session_id, method, n_targets, and each DV column
    open_targets: int
    any_previews: bool


def target_table(tables: dict[str, pd.DataFrame], session_ids: list[int]) -> pd.DataFrame:
    """Test-block targets of `session_ids` with their per-target DVs (open targets included)."""
    blocks = tables["blocks"]
    blocks = blocks[(blocks["kind"] == "test") & blocks["session_id"].isin(session_ids)]
    targets = tables["targets"].merge(
        blocks[["id", "session_id", "method"]].rename(columns={"id": "block_id"}), on="block_id"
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
        .set_index("target_id")[["style_error", "task_error"]]
    )
    out = targets[["target_id", "session_id", "method", "index", "status"]].set_index("target_id")
    out = out.join(counts).join(previews).join(last)
    out["attempts"] = out["attempts"].fillna(0).astype(float)
    out["sim_attempts"] = out["sim_attempts"].fillna(0).astype(float)
    out["style_error"] = pd.to_numeric(out["style_error"], errors="coerce").astype(float)
    out["task_error"] = pd.to_numeric(out["task_error"], errors="coerce").astype(float)
    out["success"] = (out["status"] == "succeeded").astype(float)
    return out.reset_index().sort_values(["session_id", "method", "index"]).reset_index(drop=True)


def participant_dvs(tables: dict[str, pd.DataFrame], session_ids: list[int]) -> ParticipantDVs:
    """Per (session, method) means of every DV over that participant's finished targets."""
    per_target = target_table(tables, session_ids)
    finished = per_target[per_target["status"] != "open"]
    columns = [c for c, _ in DVS]
    grouped = finished.groupby(["session_id", "method"], sort=True)
    values = grouped[columns].mean()
    values.insert(0, "n_targets", grouped.size())
    return ParticipantDVs(
        values=values.reset_index(),
        open_targets=int((per_target["status"] == "open").sum()),
        any_previews=bool(finished["sim_attempts"].sum() > 0),
    )
