"""Export: every table to CSV plus a data dictionary; the CSVs reload to the same rows."""

from __future__ import annotations

import datetime as dt

import pandas as pd
import pandas.testing as pdt
import pytest

from db import enrollment, event_log, questionnaires, recording
from db.dictionary import DESCRIPTIONS, NOT_EXPORTED
from db.export import DICTIONARY_FILE, data_dictionary, export_csv, load_csv_export, read_tables
from db.models import Base
from db.values import Attempt, NewTarget, Outcome

NOW = dt.datetime(2026, 3, 1, 9, 30, tzinfo=dt.timezone.utc)


def _fill(engine) -> None:
    """A small study with every kind of row, including NULLs, JSON, unicode and commas."""
    enrollment.ensure_study(engine, "driving", "Study 2: driving, PECAN vs APReL", ["pecan", "aprel"], now=NOW)
    reg = enrollment.register_participant(engine, "P01", "driving", now=NOW)
    enrollment.register_participant(engine, "P02", "driving", simulated=True, now=NOW)
    enrollment.withdraw_participant(engine, "P02", now=NOW)
    block = recording.start_block(engine, reg.session_id, "pecan", 0, "test", now=NOW)
    tid = recording.add_target(engine, block, NewTarget(index=0, task=None, style=(72.5, 18.25), tolerance=(15.0, 5.0),
                                                   limit=None, preview_allowed=False), now=NOW)
    shown = dt.datetime(2026, 3, 1, 9, 30, 15, 123456, tzinfo=dt.timezone.utc)
    recording.record_attempt(engine, tid, Attempt(
        kind="click", is_real=True, latent=(0.123456789, -0.987654321),
        outcomes=(Outcome(task="highway", style=(70.1, 19.9), error=2.64, within=True),
                  Outcome(task="intersection", style=(68.0, 21.0), error=5.2, within=False)),
        style_error=3.92, success=False, shown_at=shown, decision_time_ms=1532.25,
        action_key="a-1", details={"note": "first, \"quoted\"", "values": [1, 2.5]},
    ), now=dt.datetime(2026, 3, 1, 9, 30, 16, 655706, tzinfo=dt.timezone.utc))
    recording.record_attempt(engine, tid, Attempt(kind="click", is_real=True, latent=(0.5, 0.5), success=True), now=NOW)
    recording.finish_target(engine, tid, "succeeded", now=NOW)
    recording.finish_block(engine, block, now=NOW)
    questionnaires.save_questionnaire(engine, reg.session_id, "pecan", {"easy_1": 6, "easy_2": 2},
                                      {"easy_1": "easy", "easy_2": None}, now=NOW)
    questionnaires.save_open_answer(engine, reg.session_id, "pecan", "comments",
                                    "Smooth, but the corner at (1, -1) felt odd — très bien\nline two", now=NOW)
    event_log.log_event(engine, "page_shown", "consent", reg.session_id, {"page": "consent"}, now=NOW)


def test_export_round_trip(engine, tmp_path) -> None:
    _fill(engine)
    before = read_tables(engine)
    paths = export_csv(engine, tmp_path / "export")
    names = sorted(p.name for p in paths)
    assert names == sorted([f"{t.name}.csv" for t in Base.metadata.sorted_tables] + [DICTIONARY_FILE])
    after = load_csv_export(tmp_path / "export")
    assert sorted(after) == sorted(before)
    for table, frame in before.items():
        pdt.assert_frame_equal(after[table], frame, check_exact=True, obj=table)
    assert len(before["attempt_outcomes"]) == 2 and len(before["attempts"]) == 2
    assert before["attempts"].loc[0, "latent_2"] == -0.987654321
    assert before["attempts"].loc[0, "details"]["values"] == [1, 2.5]


def test_export_is_long_one_row_per_observation(engine, tmp_path) -> None:
    _fill(engine)
    frames = read_tables(engine)
    outcomes = frames["attempt_outcomes"]
    assert not outcomes.duplicated(["attempt_id", "task"]).any()
    answers = frames["questionnaire_answers"]
    assert list(answers["value"]) == [6, 2] and answers["scale"].isna().tolist() == [False, True]
    assert "token" not in frames["sessions"].columns  # resume links are secrets
    assert frames["attempts"]["acted_at"].dt.tz is not None


def test_data_dictionary_describes_every_column(tmp_path) -> None:
    dictionary = data_dictionary()
    for table in Base.metadata.sorted_tables:
        for column in table.columns:
            if (table.name, column.name) in NOT_EXPORTED:
                continue
            row = dictionary[(dictionary["table"] == table.name) & (dictionary["column"] == column.name)]
            assert len(row) == 1, f"{table.name}.{column.name}"
            assert row["description"].iloc[0] == DESCRIPTIONS[table.name][column.name]
    assert set(dictionary["type"]) <= {"integer", "float", "boolean", "datetime", "json", "text"}
    described = {(t, c) for t, cols in DESCRIPTIONS.items() for c in cols}
    schema = {(t.name, c.name) for t in Base.metadata.sorted_tables for c in t.columns}
    assert described <= schema, f"stale descriptions: {sorted(described - schema)}"


def test_export_of_empty_database_has_headers(engine, tmp_path) -> None:
    export_csv(engine, tmp_path)
    frame = pd.read_csv(tmp_path / "attempts.csv")
    assert frame.empty and "decision_time_ms" in frame.columns


def test_load_rejects_a_folder_without_dictionary(tmp_path) -> None:
    with pytest.raises(ValueError, match="no data_dictionary.csv"):
        load_csv_export(tmp_path)
