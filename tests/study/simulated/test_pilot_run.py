"""Pilots of simulated participants through the session engine: complete, consistent, deterministic rows.

Default tests use the tests' small fakes (tests/study/fakes.py) as resources, so they exercise
the whole engine and database path in seconds; the slow test runs the real driving model and pools.
"""

from __future__ import annotations

import os
import platform
import subprocess
import gzip
import json
import sqlite3
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from threadpoolctl import threadpool_limits

from db.export import read_tables
from db.models import utcnow
from study_fakes import fake_driving_resources, fake_robot_resources
from study.protocols import load_protocol
from study.simulated.params import ParticipantParams
from study.simulated.pilot import PilotError, run_pilot
from study.simulated.summary import summarize

_FAKES = {"robot": fake_robot_resources, "driving": lambda: fake_driving_resources(grid=(6, 5)),
          "followup": lambda: fake_driving_resources(grid=(6, 5))}


def _fake(protocol: str):
    res = _FAKES[protocol]()
    return lambda _protocol, _code: res


def _pilot(tmp: Path, protocol: str, n: int = 3, seed: int = 0, name: str = "p", **kw):
    url = f"sqlite:///{tmp / f'{name}-{protocol}.sqlite'}"
    return run_pilot(protocol, n, seed, url, resources=_fake(protocol), **kw)


@pytest.fixture(scope="module")
def pilots(tmp_path_factory) -> dict[str, tuple[object, dict[str, pd.DataFrame]]]:
    tmp = tmp_path_factory.mktemp("pilots")
    out = {}
    # one BLAS thread: APReL's acquisition scores tie on the fake grid, and a multi-threaded
    # reduction may break the tie differently from run to run
    with threadpool_limits(1):
        for protocol in ("robot", "driving", "followup"):
            # follow-up: one practice action per method before the experimenter skips the rest
            params = ParticipantParams(practice_attempts=1) if protocol == "followup" else None
            result = _pilot(tmp, protocol, params=params)
            out[protocol] = (result, read_tables(result.db_url))
    return out


# Wall-clock columns and the secret token differ between runs; everything else must not.
_UNSTABLE = {"created_at", "started_at", "ended_at", "finished_at", "shown_at", "acted_at", "decision_time_ms",
             "answered_at", "withdrawn_at", "token"}
_TABLES = ("sessions", "blocks", "targets", "attempts", "attempt_outcomes", "questionnaire_answers", "open_answers")
# Recorded with `PECAN_RECORD_PILOT_ROWS=1 pytest tests/study/simulated/test_pilot_run.py -k recorded`: the
# rows of the fixture's three pilots, plus the commit and the CPU they were recorded on. The pilots'
# decisions do not depend on the CPU: APReL's tied acquisition scores (mirror-image pairs of the
# fake grid) are broken by position within a tolerance (`aprel_baseline.acquisition.TIE_TOLERANCE`),
# not by the last bits a BLAS kernel leaves; only computed floats differ there, in the last bits
# (checked with OPENBLAS_CORETYPE unset, Haswell, Sandybridge and Prescott on an AMD EPYC host:
# the same decisions, style errors within 1e-15). So every integer, string and choice is compared
# exactly and every float to `FLOAT_RTOL`.
REFERENCE_ROWS = Path(__file__).with_name("data") / "pilot_rows_seed0.json.gz"
FLOAT_RTOL = 1e-9


def pilot_rows(db_url: str) -> dict:
    """Every row of a pilot database (raw SQLite values), without the wall-clock columns, plus the
    event kinds in order."""
    con = sqlite3.connect(db_url.removeprefix("sqlite:///"))
    con.row_factory = sqlite3.Row
    try:
        rows = {t: [{k: v for k, v in dict(r).items() if k not in _UNSTABLE}
                    for r in con.execute(f"SELECT * FROM {t} ORDER BY id")] for t in _TABLES}
        rows["event_kinds"] = [r[0] for r in con.execute("SELECT kind FROM events ORDER BY id")]
    finally:
        con.close()
    return rows


@pytest.mark.parametrize("protocol", ["robot", "driving", "followup"])
def test_pilot_rows_are_the_recorded_ones_on_any_cpu(pilots, protocol: str) -> None:
    """The same seed gives the recorded rows (3 participants, seed 0, follow-up
    practice_attempts=1, the tests' fakes): every decision exactly, floats to FLOAT_RTOL, whatever
    CPU the reference was recorded on (see REFERENCE_ROWS)."""
    if os.environ.get("PECAN_RECORD_PILOT_ROWS") == "1":
        _record(pilots)
    with gzip.open(REFERENCE_ROWS, "rt", encoding="utf-8") as f:
        reference = json.load(f)
    recorded_on = reference["_recorded"]
    try:
        _same_rows(pilot_rows(pilots[protocol][0].db_url), reference[protocol])
    except AssertionError as exc:
        raise AssertionError(f"{exc} (reference recorded at {recorded_on['commit']} on {recorded_on['cpu']}; "
                             "re-record (PECAN_RECORD_PILOT_ROWS=1) only when a change of decisions is intended)") from None


def _record(pilots) -> None:
    """Write REFERENCE_ROWS from this run's pilots, with the commit and the CPU model."""
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor())
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).parent).stdout.strip()
    out = {protocol: pilot_rows(result.db_url) for protocol, (result, _) in pilots.items()}
    out["_recorded"] = {"commit": commit, "cpu": cpu}
    tmp = REFERENCE_ROWS.with_suffix(".tmp")
    with gzip.open(tmp, "wt", encoding="utf-8") as f:
        json.dump(out, f)
    tmp.replace(REFERENCE_ROWS)


def test_the_same_seed_on_this_host_gives_the_same_bits(pilots, tmp_path) -> None:
    """Determinism on the host the test runs on: a second driving pilot (APReL's sampling belief
    and tie-broken queries, PECAN clicks) gives every row bit for bit, floats included."""
    with threadpool_limits(1):
        again = _pilot(tmp_path, "driving", name="again")
    assert pilot_rows(again.db_url) == pilot_rows(pilots["driving"][0].db_url)


def _same_rows(now: dict, before: dict) -> None:
    for table in (*_TABLES, "event_kinds"):
        assert len(now[table]) == len(before[table]), f"{table}: {len(now[table])} rows, recorded {len(before[table])}"
        for i, (a, b) in enumerate(zip(now[table], before[table])):
            if isinstance(a, dict):
                assert a.keys() == b.keys(), f"{table} row {i}: columns {sorted(a)} != {sorted(b)}"
                a = {k: (pytest.approx(v, rel=FLOAT_RTOL) if isinstance(v, float) else v) for k, v in a.items()}
            assert a == b, f"{table} row {i}: {a} != {b}"


def _test_targets(tables: dict[str, pd.DataFrame]) -> pd.DataFrame:
    blocks = tables["blocks"][tables["blocks"]["kind"] == "test"]
    return tables["targets"].merge(blocks[["id", "session_id", "method"]].rename(columns={"id": "block_id"}), on="block_id")


@pytest.mark.parametrize("protocol", ["robot", "driving", "followup"])
def test_pilot_completes_every_session_with_every_target_attempted(pilots, protocol: str) -> None:
    result, tables = pilots[protocol]
    p = load_protocol(protocol)
    assert result.failures == {}
    sessions = tables["sessions"]
    assert len(sessions) == 3 and set(sessions["status"]) == {"completed"}
    assert sessions["simulated"].astype(bool).all()
    targets = _test_targets(tables)
    assert len(targets) == 3 * len(p.conditions) * p.n_targets
    assert set(targets["status"]) <= {"succeeded", "exhausted"}
    attempts = tables["attempts"]
    real = attempts[attempts["is_real"].astype(bool)].groupby("target_id").size()
    assert targets["id"].isin(real.index).all(), "a test target without a real attempt"
    assert (real.reindex(targets["id"]) <= p.attempt_limit).all()
    exhausted = targets[targets["status"] == "exhausted"]["id"]
    assert (real.reindex(exhausted) == p.attempt_limit).all(), "an exhausted target below the limit"
    # questionnaires: every method, every item, 1..7; a final preference among the methods
    q = tables["questionnaire_answers"]
    assert set(q.groupby("session_id")["method"].nunique()) == {len(p.conditions)}
    assert q["value"].between(1, 7).all() and q["value"].nunique() > 2
    final = tables["open_answers"][tables["open_answers"]["method"] == "final"]
    prefs = final[final["question_id"] == "preferred_method"]["text"]
    assert len(prefs) == 3 and set(prefs) <= set(p.conditions)


def test_followup_practice_is_used_then_skipped(pilots) -> None:
    _, tables = pilots["followup"]
    practice = tables["blocks"][tables["blocks"]["kind"] == "practice"]
    assert len(practice) == 3 * 2 and practice["skipped"].astype(bool).all()
    targets = tables["targets"][tables["targets"]["block_id"].isin(practice["id"])]
    attempts = tables["attempts"][tables["attempts"]["target_id"].isin(targets["id"])]
    assert attempts.merge(targets, left_on="target_id", right_on="id").groupby("block_id").size().eq(1).all()
    assert targets["attempt_limit"].isna().all()
    skips = tables["events"][tables["events"]["kind"] == "practice_skipped"]
    assert len(skips) == 6


@pytest.mark.parametrize("protocol", ["robot", "driving", "followup"])
def test_every_style_error_matches_its_recorded_styles(pilots, protocol: str) -> None:
    _, tables = pilots[protocol]
    t = tables["targets"].rename(columns={"id": "target_id"})
    a = tables["attempts"].rename(columns={"id": "attempt_id"})
    o = tables["attempt_outcomes"].merge(a[["attempt_id", "target_id"]], on="attempt_id").merge(t, on="target_id")
    assert len(o) > 0
    if protocol == "robot":
        expected = (o["achieved_style_1"] - o["target_style_1"]).abs()
        within = expected <= o["tolerance_1"] + 1e-9
    else:
        d1, d2 = o["achieved_style_1"] - o["target_style_1"], o["achieved_style_2"] - o["target_style_2"]
        expected = np.hypot(d1, d2)
        within = (d1.abs() <= o["tolerance_1"] + 1e-9) & (d2.abs() <= o["tolerance_2"] + 1e-9)
    np.testing.assert_allclose(o["style_error"], expected, rtol=1e-9, atol=1e-9)
    assert (o["within_tolerance"].astype(bool) == within).all()
    # the attempt's style error is the mean over its tasks' outcomes
    per_attempt = o.groupby("attempt_id")["style_error"].mean()
    np.testing.assert_allclose(a.set_index("attempt_id").loc[per_attempt.index, "style_error"], per_attempt, rtol=1e-9)


@pytest.mark.parametrize("protocol", ["robot", "driving", "followup"])
def test_counterbalancing_is_balanced(pilots, protocol: str) -> None:
    _, tables = pilots[protocol]
    orders = Counter(tuple(o) for o in tables["sessions"]["condition_order"])
    assert len(orders) == 2 and max(orders.values()) - min(orders.values()) <= 1


def test_questionnaire_scales_are_reliable_but_not_perfect(tmp_path: Path) -> None:
    """Answers from latent attitudes + item noise: Cronbach's alpha well above 0, below 1."""
    from study.simulated.params import ParticipantParams
    from study.simulated.questionnaire import SurveyAnswerer
    from surveys import load_instrument

    inst = load_instrument()
    items = [(it.id, it.text, sc) for sc in inst.studies["followup"] for it in inst.scales[sc].items]
    reverse = {i: it.reverse for i, it in inst.items.items()}
    rows = []
    for k in range(60):
        s = SurveyAnswerer(ParticipantParams(), np.random.default_rng(k))
        s.form_attitude("pecan", quality=np.random.default_rng(1000 + k).uniform())
        rows.append(s.answers("pecan", items, reverse))
    df = pd.DataFrame(rows)
    for scale in inst.studies["followup"]:
        cols = [it.id for it in inst.scales[scale].items]
        x = df[cols].copy()
        for c in cols:
            if reverse[c]:
                x[c] = 8 - x[c]
        k = len(cols)
        alpha = k / (k - 1) * (1 - x.var(ddof=1).sum() / x.sum(axis=1).var(ddof=1))
        assert 0.6 < alpha < 0.97, (scale, alpha)
    assert any(reverse.values())
    neg = [c for c in df if reverse[c]]
    pos = [c for c in df if not reverse[c]]
    assert np.corrcoef(df[pos[0]], df[neg[0]])[0, 1] < 0, "reverse-worded items must run the other way"


def test_same_seed_gives_identical_attempt_rows(pilots, tmp_path: Path) -> None:
    """Participant i is the same person whatever the pilot size: rerun 2 of the 3 and compare."""
    result, first = pilots["driving"]
    again = read_tables(_pilot(tmp_path, "driving", n=2, name="again").db_url)
    other = read_tables(_pilot(tmp_path, "driving", n=2, seed=5, name="other").db_url)
    drop = ["shown_at", "acted_at", "decision_time_ms"]

    def rows(tables: dict[str, pd.DataFrame], sessions: list[int]) -> pd.DataFrame:
        targets = tables["targets"].merge(tables["blocks"][["id", "session_id"]].rename(columns={"id": "block_id"}), on="block_id")
        keep = targets[targets["session_id"].isin(sessions)]["id"]
        a = tables["attempts"]
        return a[a["target_id"].isin(keep)].drop(columns=drop).reset_index(drop=True)

    ids = sorted(first["sessions"]["id"])[:2]
    pd.testing.assert_frame_equal(rows(first, ids), rows(again, sorted(again["sessions"]["id"])))
    a, b = rows(first, ids), rows(other, sorted(other["sessions"]["id"]))
    assert not (len(a) == len(b) and np.allclose(a["latent_1"].fillna(0), b["latent_1"].fillna(0))
                and a["choice"].fillna(-1).tolist() == b["choice"].fillna(-1).tolist())


def test_summary_has_mean_and_se_per_method(pilots) -> None:
    result, _ = pilots["followup"]
    s = summarize(result.db_url, "followup", ["pecan", "aprel"])
    assert set(s) == {"pecan", "aprel"}
    for method in s.values():
        assert set(method) == {"attempts", "style_error", "success_rate"}
        for v in method.values():
            assert v["n"] == 3 and v["mean"] is not None and v["se"] is not None and v["se"] >= 0
        assert 1 <= method["attempts"]["mean"] <= 10 and 0 <= method["success_rate"]["mean"] <= 1
    json.dumps(s)


# ------------------------------------------------------------------ bad input
def test_unknown_protocol_and_bad_counts_are_refused(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'x.sqlite'}"
    with pytest.raises(PilotError, match="unknown study 'nope'.*followup"):
        run_pilot("nope", 3, 0, url)
    with pytest.raises(PilotError, match="participants must be an integer >= 1"):
        run_pilot("followup", 0, 0, url)
    with pytest.raises(PilotError, match="seed must be an integer >= 0"):
        run_pilot("followup", 1, -1, url)


def test_live_database_is_refused_without_allow_live(tmp_path: Path, monkeypatch) -> None:
    live = f"sqlite:///{tmp_path / 'live.sqlite'}"
    monkeypatch.setenv("PECAN_STUDY_DB_URL", live)
    with pytest.raises(PilotError, match="live study database.*--allow-live"):
        run_pilot("robot", 1, 0, live, resources=_fake("robot"))
    # the same file spelled differently is still the live one
    with pytest.raises(PilotError, match="live study database"):
        run_pilot("robot", 1, 0, f"sqlite:///{tmp_path}/./live.sqlite", resources=_fake("robot"))
    assert not (tmp_path / "live.sqlite").exists()
    result = run_pilot("robot", 1, 0, live, resources=_fake("robot"), allow_live=True)
    assert result.failures == {} and len(result.codes) == 1


def test_database_with_real_participants_or_earlier_pilot_is_refused(tmp_path: Path) -> None:
    from db import enrollment
    from db.session import init_db

    url = f"sqlite:///{tmp_path / 'real.sqlite'}"
    p = load_protocol("robot")
    engine = init_db(url)
    enrollment.ensure_study(engine, p.id, p.title, list(p.conditions), now=utcnow())
    enrollment.register_participant(engine, "P01", "robot", now=utcnow())
    engine.dispose()
    with pytest.raises(PilotError, match="1 real participant.*'P01'.*--allow-live"):
        run_pilot("robot", 1, 0, url, resources=_fake("robot"))
    with pytest.raises(PilotError, match="real participant"):
        run_pilot("robot", 1, 0, url, resources=_fake("robot"), fresh=True)
    assert (tmp_path / "real.sqlite").exists(), "--fresh must never delete a file with real participants"
    pilot_url = f"sqlite:///{tmp_path / 'again.sqlite'}"
    run_pilot("robot", 1, 0, pilot_url, resources=_fake("robot"))
    with pytest.raises(PilotError, match="already holds 1 session.*--fresh"):
        run_pilot("robot", 1, 0, pilot_url, resources=_fake("robot"))
    assert run_pilot("robot", 1, 0, pilot_url, resources=_fake("robot"), fresh=True).failures == {}


def test_a_failing_session_is_withdrawn_and_reported(tmp_path: Path) -> None:
    def broken(_protocol, code):
        raise RuntimeError("model file corrupt")

    result = run_pilot("robot", 2, 0, f"sqlite:///{tmp_path / 'broken.sqlite'}", resources=broken)
    assert set(result.failures) == set(result.codes)
    assert all("model file corrupt" in v for v in result.failures.values())
    tables = read_tables(result.db_url)
    assert tables["participants"]["withdrawn"].astype(bool).all()


@pytest.mark.slow
def test_followup_pilot_with_the_real_models(tmp_path: Path) -> None:
    """End to end with the real pieces: trained driving PECAN (cached by study.models), the
    real driving measure, data set and APReL pools."""
    result = run_pilot("followup", 2, 0, f"sqlite:///{tmp_path / 'real.sqlite'}")
    assert result.failures == {}
    s = summarize(result.db_url, "followup", ["pecan", "aprel"])
    assert s["pecan"]["attempts"]["n"] == 2 and 1 <= s["aprel"]["attempts"]["mean"] <= 10


@pytest.mark.slow
def test_robot_pilot_with_the_real_models(tmp_path: Path) -> None:
    """End to end with per-participant PECAN and SeGMA trained by study.models (about a
    minute per participant when not cached), the pybullet measure and the simulated backend."""
    result = run_pilot("robot", 1, 0, f"sqlite:///{tmp_path / 'robot.sqlite'}")
    assert result.failures == {}
    s = summarize(result.db_url, "robot", ["pecan", "segma"])
    assert all(1 <= s[m]["attempts"]["mean"] <= 3 for m in ("pecan", "segma"))


def test_a_refused_robot_motion_does_not_stop_the_simulated_participant(tmp_path: Path) -> None:
    """A backend that refuses some executions (as for a decoded path outside the joint limits):
    the pilot still runs to the end, and the refused attempts are recorded with no outcome."""
    res = fake_robot_resources()
    real_backend = res.backend

    class _RefusingBackend:
        calls = 0

        def execute(self, path, task):
            type(self).calls += 1
            if type(self).calls % 2 == 1:
                raise ValueError("joint 3 outside its limits")
            return real_backend.execute(path, task)

    res.backend = _RefusingBackend()
    url = f"sqlite:///{tmp_path / 'refused.sqlite'}"
    result = run_pilot("robot", 1, 0, url, resources=lambda _p, _c: res)
    assert not result.failures
    from db.export import read_tables

    tables = read_tables(url)
    attempts, outcomes = tables["attempts"], tables["attempt_outcomes"]
    refused = attempts[attempts["details"].astype(str).str.contains("refused")]
    assert len(refused) >= 1
    assert not set(refused["id"]) & set(outcomes["attempt_id"])
    assert (tables["sessions"]["status"] == "completed").all()


def test_a_fake_clock_gives_exact_decision_times_end_to_end(tmp_path: Path) -> None:
    """Issue 18: one injected clock from registration through every action of a pilot: each
    attempt's decision time is exactly acted_at − shown_at (the simulated think time plus one
    tick), and two pilots on the same fake clock write the same rows, timestamps included."""
    import datetime as dt

    from sqlalchemy import select

    from db import models as m
    from db.session import make_engine, session_scope

    def ticking(step_ms: int = 250):
        t = [dt.datetime(2026, 3, 2, 9, 0, tzinfo=dt.timezone.utc)]

        def clock() -> dt.datetime:
            t[0] += dt.timedelta(milliseconds=step_ms)
            return t[0]
        return clock

    params = ParticipantParams(practice_attempts=1)
    with threadpool_limits(1):
        urls = [_pilot(tmp_path, "followup", n=2, name=f"clock{i}", params=params, clock=ticking()).db_url
                for i in range(2)]
    engine = make_engine(urls[0])
    with session_scope(engine, read_only=True) as s:
        attempts = s.scalars(select(m.Attempt)).all()
    engine.dispose()
    assert len(attempts) > 20
    for a in attempts:
        assert a.shown_at < a.acted_at
        # to the microsecond the clock ticks in (float ms: the code's (now - shown).total_seconds() * 1000)
        assert a.decision_time_ms == pytest.approx((a.acted_at - a.shown_at) / dt.timedelta(milliseconds=1), abs=1e-9)
    tables = [pilot_rows_with_times(u) for u in urls]
    assert tables[0] == tables[1]


def pilot_rows_with_times(db_url: str) -> dict:
    """Every row of every pilot table (raw SQLite values, timestamps included), without the tokens."""
    con = sqlite3.connect(db_url.removeprefix("sqlite:///"))
    con.row_factory = sqlite3.Row
    try:
        return {t: [{k: v for k, v in dict(r).items() if k != "token"} for r in con.execute(f"SELECT * FROM {t} ORDER BY id")]
                for t in (*_TABLES, "events")}
    finally:
        con.close()

