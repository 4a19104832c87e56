"""The analysis files of `db export`: trials.csv (one row per attempt, no joins), its codebook,
the DV definitions and the instrument."""

from __future__ import annotations

import pandas as pd
import pytest

from db import enrollment, recording
from db.models import utcnow
from db.values import Attempt, NewTarget, Outcome
from db.dictionary import DESCRIPTIONS, DV_DEFINITIONS
from db.export import read_tables
from db.export_trials import TRIAL_COLUMNS, export_analysis_files, trial_table
from surveys import load_instrument


def _fill(engine) -> int:
    """Two participants: P01 (pecan then aprel, 3 actions on one target, 2 tasks measured),
    P02 withdrawn. Returns P01's session id."""
    enrollment.ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"], now=utcnow())
    reg = enrollment.register_participant(engine, "P01", "driving", now=utcnow())
    other = enrollment.register_participant(engine, "P02", "driving", now=utcnow())
    practice = recording.start_block(engine, reg.session_id, "pecan", 0, "practice", now=utcnow())
    pt = recording.add_target(engine, practice, NewTarget(index=0, task=None, style=(60.0, 20.0), tolerance=(15.0, 5.0), limit=None, preview_allowed=False), now=utcnow())
    recording.record_attempt(engine, pt, Attempt(kind="click", is_real=True, latent=(0.0, 0.0), style_error=9.0), now=utcnow())
    block = recording.start_block(engine, reg.session_id, "pecan", 0, "test", now=utcnow())
    tid = recording.add_target(engine, block, NewTarget(index=0, task=None, style=(70.0, 20.0), tolerance=(15.0, 5.0), limit=10, preview_allowed=False), now=utcnow())
    recording.record_attempt(engine, tid, Attempt(kind="click", is_real=True, latent=(0.1, 0.2), style_error=30.0, outcomes=(Outcome(task="highway", style=(40.0, 10.0), error=31.6, within=False),)), now=utcnow())
    recording.record_attempt(engine, tid, Attempt(kind="preview", is_real=False, latent=(0.3, 0.2)), now=utcnow())
    recording.record_attempt(engine, tid, Attempt(kind="click", is_real=True, latent=(0.5, 0.5), style_error=5.0, success=True, decision_time_ms=1200.5, outcomes=(Outcome(task="highway", style=(73.0, 24.0), error=5.0, within=True),
                  Outcome(task="intersection", style=(65.0, 18.0), error=5.39, within=True),)), now=utcnow())
    recording.finish_target(engine, tid, "succeeded", now=utcnow())
    b2 = recording.start_block(engine, reg.session_id, "aprel", 1, "test", now=utcnow())
    t2 = recording.add_target(engine, b2, NewTarget(index=0, task=None, style=(50.0, 25.0), tolerance=(15.0, 5.0), limit=10, preview_allowed=False), now=utcnow())
    recording.record_attempt(engine, t2, Attempt(kind="query", is_real=True, query=(1, 2), choice=0, style_error=12.0), now=utcnow())
    b3 = recording.start_block(engine, other.session_id, "pecan", 0, "test", now=utcnow())
    t3 = recording.add_target(engine, b3, NewTarget(index=0, task=None, style=(50.0, 25.0), tolerance=(15.0, 5.0), limit=10, preview_allowed=False), now=utcnow())
    recording.record_attempt(engine, t3, Attempt(kind="click", is_real=True, latent=(0.0, 0.0), style_error=1.0), now=utcnow())
    enrollment.withdraw_participant(engine, "P02", now=utcnow())
    return reg.session_id


def test_trial_table_one_row_per_attempt_with_everything(engine) -> None:
    session = _fill(engine)
    trials = trial_table(read_tables(engine))
    assert list(trials.columns) == [c for c, _, _ in TRIAL_COLUMNS]
    assert len(trials) == len(read_tables(engine)["attempts"]) == 6
    test = trials[(trials["session_id"] == session) & (trials["method"] == "pecan")
                  & (trials["block_kind"] == "test")]
    assert list(test["attempt_number"]) == [1, 2, 3]
    assert list(test["real_attempt_number"].astype("object")) == [1, pd.NA, 2]
    assert list(test["is_last_real"]) == [False, False, True]
    last = test.iloc[2]
    assert last["participant"] == "P01" and last["period"] == 1 and last["attempt_limit"] == 10
    # achieved style: mean over the two tasks; error per dimension in its own unit
    assert last["achieved_style_1"] == pytest.approx(69.0) and last["achieved_style_2"] == pytest.approx(21.0)
    assert last["style_error_1"] == pytest.approx((3 + 5) / 2)  # km/h
    assert last["style_error_2"] == pytest.approx((4 + 2) / 2)  # ft
    assert last["n_tasks_measured"] == 2 and last["decision_time_ms"] == 1200.5
    aprel = trials[trials["method"] == "aprel"].iloc[0]
    assert aprel["period"] == 2 and aprel["condition_order"] == "pecan>aprel"
    assert aprel["query_a"] == 1 and aprel["choice"] == 0
    # the report's filter: P01 is registered, not completed -> nothing in the analysis yet;
    # practice and the withdrawn participant never count
    assert not trials["in_analysis"].any()
    assert trials.loc[trials["participant"] == "P02", "withdrawn"].all()


def test_analysis_files_load_without_joins(engine, tmp_path) -> None:
    _fill(engine)
    paths = export_analysis_files(read_tables(engine), tmp_path, load_instrument().rows())
    assert sorted(p.name for p in paths) == [
        "dv_definitions.csv", "instrument.csv", "trials.csv", "trials_dictionary.csv"]
    trials = pd.read_csv(tmp_path / "trials.csv")  # R: read.csv("trials.csv") (checked by hand)
    assert len(trials) == 6 and trials["is_real"].dtype == bool and trials["in_analysis"].dtype == bool
    assert trials["style_error_1"].dtype == float
    book = pd.read_csv(tmp_path / "trials_dictionary.csv")
    assert list(book["column"]) == list(trials.columns)


def test_instrument_export_has_every_item_reverse_flag_range_and_the_preference(tmp_path) -> None:
    export_analysis_files(_empty_tables(), tmp_path, load_instrument().rows())
    inst = load_instrument()
    table = pd.read_csv(tmp_path / "instrument.csv", keep_default_na=False, dtype=str)
    likert = table[table["kind"] == "likert"].set_index("id")
    assert set(likert.index) == set(inst.items)
    for item_id, item in inst.items.items():
        row = likert.loc[item_id]
        assert row["text"] == item.text and row["scale"] == item.scale
        assert row["reverse"] == ("TRUE" if item.reverse else "FALSE")
        assert (row["min"], row["max"]) == ("1", "7")
    preference = table[table["preference"] == "TRUE"]
    assert list(preference["id"]) == [inst.final_question.id] and preference["kind"].iloc[0] == "choice"
    # the closing free-text question the app stores as (final, comments) is in the instrument now
    closing = table[(table["id"] == "comments")]
    assert len(closing) == 1 and closing["asked"].iloc[0] == "once, at the end"


def _empty_tables() -> dict[str, pd.DataFrame]:
    from db.models import Base

    return {t.name: pd.DataFrame(columns=[c.name for c in t.columns]) for t in Base.metadata.sorted_tables}


def test_dv_definitions_cover_every_report_dv_and_dictionary_fixes(tmp_path) -> None:
    from analysis.dvs import DVS

    defined = {row[0] for row in DV_DEFINITIONS}
    assert {c for c, _ in DVS} <= defined and {"period", "at_cap", "preference"} <= defined
    export_analysis_files(_empty_tables(), tmp_path, load_instrument().rows())
    dvs = pd.read_csv(tmp_path / "dv_definitions.csv")
    assert dvs["filter"].str.contains("test blocks only").all()
    assert "id of the scale" in DESCRIPTIONS["questionnaire_answers"]["scale"]
    assert "preferred_method is THE PREFERENCE QUESTION" in DESCRIPTIONS["open_answers"]["question_id"]
    assert pd.read_csv(tmp_path / "trials.csv").empty
