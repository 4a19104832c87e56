"""The pilot's summary: per method, means and standard errors over participants of per-target figures.

Per target of a test block (`analysis.dvs`, the same figures the report uses): attempts = real
attempts (clicks, executions or answers), style_error = the last real attempt's style error (driving:
mean over tasks of the Euclidean error in (km/h, ft); robot: cm), success = the target ended
'succeeded'. Each is averaged over a participant's targets with one method, then mean and standard
error (sd with ddof 1 / √n) over the completed sessions of the study.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

MEASURES = ("attempts", "style_error", "success_rate")


def _mean_se(values: list[float]) -> dict[str, Any]:
    vals = [v for v in values if v is not None and math.isfinite(v)]
    n = len(vals)
    if n == 0:
        return {"mean": None, "se": None, "n": 0}
    mean = sum(vals) / n
    se = math.sqrt(sum((v - mean) ** 2 for v in vals) / (n - 1) / n) if n > 1 else None
    return {"mean": mean, "se": se, "n": n}


def summarize(db_url: str, study_id: str, conditions: list[str]) -> dict[str, Any]:
    """{method: {attempts|style_error|success_rate: {mean, se, n}}} over completed sessions."""
    from analysis.dvs import participant_dvs
    from db.export import read_tables

    tables = read_tables(db_url)
    sessions = tables["sessions"]
    done = sessions[(sessions["study_id"] == study_id) & (sessions["status"] == "completed")]
    dvs = participant_dvs(tables, [int(i) for i in done["id"]]).values
    out: dict[str, Any] = {}
    for method in conditions:
        rows = dvs[dvs["method"] == method]
        out[method] = {
            "attempts": _mean_se(rows["attempts"].tolist()),
            "style_error": _mean_se(rows["style_error"].tolist()),
            "success_rate": _mean_se(rows["success"].tolist()),
        }
    return out


def write_summary(summary: dict[str, Any], path: str | Path) -> Path:
    """Write the summary as indented JSON (creating the folder)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return p
