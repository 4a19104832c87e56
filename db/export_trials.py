"""Analysis-ready export files beside the table CSVs: one long trial-level table, its codebook,
the DV definitions and the questionnaire instrument.

`trials.csv` has one row per attempt (previews and practice included, flagged) with everything an
analysis needs and no joins: participant, study, method, period, block kind, target (task, styles,
tolerances, limit, status), attempt (number, real-attempt number, kind, latent point or query),
achieved style (mean over the tasks the attempt was measured in), errors per dimension, success,
decision time, and `in_analysis` (the report's filter, `db.dictionary.DV_FILTER`). Booleans are
TRUE/FALSE (R's `read.csv` and pandas read them as logical), missing values empty, times ISO 8601.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import pandas as pd

from db.dictionary import DV_COLUMNS, dv_definitions
from db.export import make_export_dir, open_private

TRIALS_FILE = "trials.csv"
TRIALS_DICTIONARY_FILE = "trials_dictionary.csv"
DV_FILE = "dv_definitions.csv"
INSTRUMENT_FILE = "instrument.csv"

# (column, type, description) of trials.csv, in file order
TRIAL_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("participant", "text", "participant code (pseudonymous)"),
    ("session_id", "integer", "sessions.id"),
    ("study", "text", "study id: robot, driving or followup"),
    ("simulated", "boolean", "true for a simulated participant (pilot)"),
    ("session_status", "text", "registered, in_progress, completed or withdrawn"),
    ("withdrawn", "boolean", "true if the participant withdrew"),
    ("condition_order", "text", "the participant's method order, e.g. pecan>aprel"),
    ("method", "text", "method of the block, e.g. pecan, aprel, segma"),
    ("period", "integer", "1-based position of the method in the participant's order"),
    ("block_kind", "text", "practice or test (the report analyses test blocks only)"),
    ("target_id", "integer", "targets.id"),
    ("target_index", "integer", "0-based order of the target within the block"),
    ("target_task", "text", "task of the target (robot); empty = every task (driving)"),
    ("target_style_1", "float", "target style dimension 1 (driving: km/h; robot: cm)"),
    ("target_style_2", "float", "target style dimension 2 (driving: ft; robot: empty)"),
    ("tolerance_1", "float", "success tolerance on dimension 1, same unit"),
    ("tolerance_2", "float", "success tolerance on dimension 2, same unit"),
    ("attempt_limit", "integer", "maximum number of real attempts; empty = no limit"),
    ("target_status", "text", "succeeded, exhausted (limit reached: censored) or open"),
    ("attempt_id", "integer", "attempts.id"),
    ("attempt_number", "integer", "1-based number among all actions on the target (previews too)"),
    ("real_attempt_number", "integer", "1-based number among the real attempts; empty for previews"),
    ("kind", "text", "click, slider, preview or query"),
    ("is_real", "boolean", "true for a real attempt (counts toward the limit and the DV)"),
    ("is_last_real", "boolean", "true for the target's last real attempt (the error DVs use it)"),
    ("attempt_task", "text", "task acted in (robot); empty = all tasks"),
    ("latent_1", "float", "chosen canonical-space coordinate 1 (PECAN/SeGMA)"),
    ("latent_2", "float", "chosen canonical-space coordinate 2; empty for a 1D slider"),
    ("query_a", "integer", "APReL: pool index of the first trajectory shown"),
    ("query_b", "integer", "APReL: pool index of the second trajectory shown"),
    ("choice", "integer", "APReL: 0 first preferred, 1 second"),
    ("n_tasks_measured", "integer", "number of tasks the achieved style was measured in"),
    ("achieved_style_1", "float", "achieved style dimension 1, mean over the measured tasks"),
    ("achieved_style_2", "float", "achieved style dimension 2, mean over the measured tasks"),
    ("style_error", "float", "style error of the attempt (driving: Euclidean in (km/h, ft) "
     "averaged over tasks; robot: cm)"),
    ("style_error_1", "float", "|achieved - target| in dimension 1 (km/h or cm), mean over tasks"),
    ("style_error_2", "float", "|achieved - target| in dimension 2 (ft), mean over tasks"),
    ("task_error", "float", "robot: final position error, cm"),
    ("success", "boolean", "true if the attempt reached the target within tolerance"),
    ("decision_time_ms", "float", "time from the stimulus on screen to the action, milliseconds: from the "
     "browser's clock when decision_time_source is 'browser', else from the server's"),
    ("decision_time_source", "text", "browser (browser_acted_ms - browser_shown_ms), server (acted_at - "
     "shown_at, includes network and server delays) or given (set by the caller, e.g. the pilot)"),
    ("browser_shown_ms", "float", "BROWSER clock: stimulus first painted, Unix epoch ms of the "
     "participant's computer (performance.timeOrigin + performance.now())"),
    ("browser_acted_ms", "float", "BROWSER clock: the participant's press (pointer down / Enter), same clock"),
    ("shown_at", "datetime", "SERVER clock: when the server first sent the page (UTC, ISO 8601)"),
    ("acted_at", "datetime", "SERVER clock: when the server recorded the action (UTC, ISO 8601)"),
    ("in_analysis", "boolean", "true if the report's DVs use this row's target: completed, not "
     "withdrawn, test block, target not open"),
)


def _bool(series: pd.Series) -> pd.Series:
    return series.astype("boolean").fillna(False).astype(bool)


def trial_table(tables: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """One row per attempt, joined to its target, block, session and participant (`TRIAL_COLUMNS`)."""
    sessions = tables["sessions"].rename(columns={"id": "session_id", "study_id": "study",
                                                   "status": "session_status"})
    people = tables["participants"][["id", "code", "withdrawn"]].rename(
        columns={"id": "participant_id", "code": "participant"})
    sessions = sessions.merge(people, on="participant_id", how="left")
    sessions["condition_order"] = [
        ">".join(map(str, v)) if isinstance(v, (list, tuple)) else ("" if v is None else str(v))
        for v in sessions["condition_order"]
    ]
    blocks = tables["blocks"].rename(columns={"id": "block_id", "kind": "block_kind"})
    blocks["period"] = pd.to_numeric(blocks["position"], errors="coerce") + 1
    targets = tables["targets"].rename(columns={
        "id": "target_id", "index": "target_index", "task": "target_task", "status": "target_status"})
    attempts = tables["attempts"].rename(columns={"id": "attempt_id", "number": "attempt_number",
                                                  "task": "attempt_task"})
    rows = (attempts.merge(targets, on="target_id", how="left")
            .merge(blocks, on="block_id", how="left")
            .merge(sessions, on="session_id", how="left"))
    for col in ("browser_shown_ms", "browser_acted_ms", "decision_time_source"):  # exports before 0002
        if col not in rows.columns:
            rows[col] = None
    rows["is_real"] = _bool(rows["is_real"].fillna(True))
    rows = rows.sort_values(["session_id", "period", "block_kind", "target_index", "attempt_number"],
                            kind="stable").reset_index(drop=True)
    real_rank = rows[rows["is_real"]].groupby("target_id").cumcount() + 1
    rows["real_attempt_number"] = pd.array([pd.NA] * len(rows), dtype="Int64")
    rows.loc[real_rank.index, "real_attempt_number"] = real_rank.to_numpy()
    last = rows[rows["is_real"]].groupby("target_id")["attempt_number"].transform("max")
    rows["is_last_real"] = False
    rows.loc[last.index, "is_last_real"] = (rows.loc[last.index, "attempt_number"] == last).to_numpy()
    outcomes = tables["attempt_outcomes"]
    if len(outcomes):
        per = outcomes.merge(rows[["attempt_id", "target_style_1", "target_style_2"]], on="attempt_id")
        for k in (1, 2):
            achieved = pd.to_numeric(per[f"achieved_style_{k}"], errors="coerce").astype(float)
            per[f"style_error_{k}"] = (achieved - per[f"target_style_{k}"].astype(float)).abs()
            per[f"achieved_style_{k}"] = achieved
        summary = per.groupby("attempt_id").agg(
            n_tasks_measured=("task", "size"), achieved_style_1=("achieved_style_1", "mean"),
            achieved_style_2=("achieved_style_2", "mean"), style_error_1=("style_error_1", "mean"),
            style_error_2=("style_error_2", "mean"))
        rows = rows.merge(summary, left_on="attempt_id", right_index=True, how="left")
    else:
        for col in ("n_tasks_measured", "achieved_style_1", "achieved_style_2", "style_error_1",
                    "style_error_2"):
            rows[col] = math.nan
    rows["n_tasks_measured"] = pd.to_numeric(rows["n_tasks_measured"]).fillna(0).astype("Int64")
    withdrawn = _bool(rows["withdrawn"]) | (rows["session_status"] == "withdrawn")
    rows["in_analysis"] = (~withdrawn & (rows["session_status"] == "completed")
                           & (rows["block_kind"] == "test") & (rows["target_status"] != "open"))
    rows["withdrawn"] = _bool(rows["withdrawn"])
    return rows[[c for c, _, _ in TRIAL_COLUMNS]].reset_index(drop=True)


def _cell(x: Any, kind: str) -> str:
    if x is None or x is pd.NA or (not isinstance(x, (list, dict)) and pd.isna(x)):
        return ""
    if kind == "boolean":
        return "TRUE" if bool(x) else "FALSE"
    if kind == "integer":
        return str(int(x))
    if kind == "float":
        return repr(float(x))
    if kind == "datetime":
        return pd.Timestamp(x).isoformat()
    return str(x)


def _write_rows(path: Path, columns: list[str], rows: list[list[str]]) -> Path:
    with open_private(path) as fh:  # 0600, as the database
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(columns)
        writer.writerows(rows)
    return path


def write_trials(tables: dict[str, pd.DataFrame], out: Path) -> list[Path]:
    """Write trials.csv and trials_dictionary.csv into `out`; returns the two paths."""
    frame = trial_table(tables)
    kinds = [k for _, k, _ in TRIAL_COLUMNS]
    rows = [[_cell(x, k) for x, k in zip(r, kinds)] for r in frame.itertuples(index=False, name=None)]
    trials = _write_rows(out / TRIALS_FILE, list(frame.columns), rows)
    dictionary = _write_rows(out / TRIALS_DICTIONARY_FILE, ["column", "type", "description"],
                             [list(c) for c in TRIAL_COLUMNS])
    return [trials, dictionary]


def write_dv_definitions(out: Path) -> Path:
    """Write dv_definitions.csv (every DV the report uses, with its unit, level and filter)."""
    return _write_rows(out / DV_FILE, DV_COLUMNS,
                       [[row[c] for c in DV_COLUMNS] for row in dv_definitions()])


INSTRUMENT_COLUMNS = ["kind", "id", "asked", "scale", "scale_label", "text", "reverse", "min",
                      "max", "scoring", "studies", "preference"]


def write_instrument(out: Path, instrument_rows: list[dict[str, object]]) -> Path:
    """Write instrument.csv from `surveys.Instrument.rows()` (db does not import surveys): every
    item (id, text, scale, reverse flag, 1-7 range) and question."""
    rows = []
    for row in instrument_rows:
        cells = []
        for c in INSTRUMENT_COLUMNS:
            v = row.get(c)
            cells.append("" if v is None else ("TRUE" if v is True else "FALSE" if v is False else str(v)))
        rows.append(cells)
    return _write_rows(out / INSTRUMENT_FILE, INSTRUMENT_COLUMNS, rows)


def export_analysis_files(tables: dict[str, pd.DataFrame], out_dir: str | Path,
                          instrument_rows: list[dict[str, object]]) -> list[Path]:
    """trials.csv, trials_dictionary.csv, dv_definitions.csv and instrument.csv in `out_dir`
    (`instrument_rows`: `surveys.load_instrument().rows()`, passed in by the caller)."""
    out = Path(out_dir)
    make_export_dir(out)
    return [*write_trials(tables, out), write_dv_definitions(out), write_instrument(out, instrument_rows)]
