"""Which sessions the report analyses, and a plain-language statement of that filter."""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

FILTER_RULES = (
    "Participants marked withdrawn (and sessions with status 'withdrawn') are excluded entirely.",
    "Sessions whose status is not 'completed' (registered, in progress) are excluded.",
    "Simulated sessions (sessions.simulated = true) are included but flagged and counted.",
    "Only test blocks are analysed (practice blocks are ignored); targets still 'open' are excluded.",
    "Questionnaire items are reverse-scored at analysis time (8 - x) per the instrument file.",
)


@dataclass(frozen=True)
class Selection:
    """The included sessions of every study and what was left out, with counts."""

    sessions: pd.DataFrame  # included: session_id, study_id, code, simulated, condition_order
    counts: pd.DataFrame  # per study: enrolled, withdrawn, incomplete, included, simulated

    def study_sessions(self, study_id: str) -> pd.DataFrame:
        """The included sessions of `study_id`."""
        return self.sessions[self.sessions["study_id"] == study_id]


def _as_bool(series: pd.Series) -> pd.Series:
    return series.fillna(False).astype(bool)


def select_sessions(tables: dict[str, pd.DataFrame]) -> Selection:
    """Apply the report's data filter (see `FILTER_RULES`) to the sessions table."""
    sessions = tables["sessions"].rename(columns={"id": "session_id"})
    participants = tables["participants"][["id", "code", "withdrawn"]].rename(
        columns={"id": "participant_id"}
    )
    merged = sessions.merge(participants, on="participant_id", how="left")
    withdrawn = _as_bool(merged["withdrawn"]) | _as_bool(merged["status"] == "withdrawn")
    completed = (merged["status"] == "completed").fillna(False).astype(bool)
    simulated = _as_bool(merged["simulated"])
    merged = merged.assign(
        _withdrawn=withdrawn.to_numpy(),
        _incomplete=(~withdrawn & ~completed).to_numpy(),
        _included=(~withdrawn & completed).to_numpy(),
        simulated=simulated.to_numpy(),
    )
    studies = sorted(set(merged["study_id"].astype(str)) | set(tables["studies"]["id"].astype(str)))
    rows = []
    for study in studies:
        s = merged[merged["study_id"].astype(str) == study]
        rows.append(
            {
                "study_id": study,
                "enrolled": len(s),
                "withdrawn": int(s["_withdrawn"].sum()),
                "incomplete": int(s["_incomplete"].sum()),
                "included": int(s["_included"].sum()),
                "simulated_included": int((s["_included"] & s["simulated"]).sum()),
            }
        )
    included = merged[merged["_included"]]
    keep = ["session_id", "study_id", "code", "simulated", "condition_order"]
    return Selection(
        sessions=included[keep].sort_values("session_id").reset_index(drop=True),
        counts=pd.DataFrame(rows, columns=[
            "study_id", "enrolled", "withdrawn", "incomplete", "included", "simulated_included"
        ]),
    )
