"""Privacy (issue 19 D5, D12): CSV formulas neutralised, database files private, delete leaves
nothing of the participant's files or in-memory models behind."""

from __future__ import annotations

import csv
import json
import os
import stat
import struct
from pathlib import Path

import pytest

from db import enrollment, event_log, questionnaires, study_sessions
from db.models import utcnow
from db.export import data_dictionary, export_csv, load_csv_export, neutralise_formula, read_tables
from db.session import init_db

INJECTIONS = [
    '=HYPERLINK("http://evil.example/?leak="&A1,"click me")',
    "+cmd|' /C calc'!A0",
    "-2+3+cmd|' /C calc'!A0",
    "@SUM(1+1)*cmd|' /C calc'!A0",
    "\t=1+1",
    "\r=1+1",
    "'already quoted",
]
PLAIN = ["I liked the slider", "2 + 2 is fine", "", "ümlaut = ok"]


# ------------------------------------------------------------------------------------ D5: CSV
def test_neutralise_formula_prefixes_exactly_the_dangerous_cells() -> None:
    for text in INJECTIONS:
        assert neutralise_formula(text) == "'" + text
    for text in PLAIN:
        assert neutralise_formula(text) == text


def test_export_neutralises_formulas_and_round_trips(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 's.sqlite'}"
    engine = init_db(url)
    enrollment.ensure_study(engine, "driving", "Study 2", ["pecan", "aprel"], now=utcnow())
    reg = enrollment.register_participant(engine, "P01", "driving", now=utcnow())
    for i, text in enumerate(INJECTIONS + PLAIN):
        questionnaires.save_open_answer(engine, reg.session_id, "final", f"q{i}", text, now=utcnow())
    event_log.log_event(engine, "note", "=1+2", session_id=reg.session_id, now=utcnow())
    export_csv(engine, tmp_path / "out")
    for path in (tmp_path / "out").glob("*.csv"):
        with path.open(newline="", encoding="utf-8") as fh:
            for row in csv.reader(fh):
                for cell in row:
                    assert not cell.startswith(("=", "+", "@", "\t", "\r")), (path.name, cell)
                    # '-' starts JSON numbers; no text cell may start with it
                    assert not cell.startswith("-") or cell[1:2].isdigit(), (path.name, cell)
    with (tmp_path / "out" / "open_answers.csv").open(newline="", encoding="utf-8") as fh:
        cells = [r["text"] for r in csv.DictReader(fh)]
    assert cells[: len(INJECTIONS)] == ["'" + t for t in INJECTIONS]
    assert cells[len(INJECTIONS):] == PLAIN
    back = load_csv_export(tmp_path / "out")
    original = read_tables(engine)
    assert list(back["open_answers"]["text"].fillna("")) == list(original["open_answers"]["text"].fillna(""))
    assert list(back["open_answers"]["text"])[: len(INJECTIONS)] == INJECTIONS
    assert "=1+2" in list(back["events"]["message"])
    engine.dispose()


def test_data_dictionary_documents_the_escape() -> None:
    d = data_dictionary()
    text = d[(d["table"] == "open_answers") & (d["column"] == "text")]["description"].iloc[0]
    assert "formulas neutralised" in text and "load_csv_export removes it" in text


# -------------------------------------------------------------------- D5: database file modes
def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_new_sqlite_files_are_private_whatever_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o022)  # the usual umask: files 0644
    try:
        path = tmp_path / "new.sqlite"
        engine = init_db(f"sqlite:///{path}")
        enrollment.ensure_study(engine, "robot", "Study 1", ["pecan", "segma"], now=utcnow())
        wal, shm = Path(f"{path}-wal"), Path(f"{path}-shm")
        assert wal.is_file() and shm.is_file()  # WAL mode: both exist while the engine is open
        assert (_mode(path), _mode(wal), _mode(shm)) == (0o600, 0o600, 0o600)
        engine.dispose()
    finally:
        os.umask(old)


def test_init_tightens_an_existing_world_readable_database(tmp_path: Path) -> None:
    path = tmp_path / "old.sqlite"
    init_db(f"sqlite:///{path}").dispose()
    os.chmod(path, 0o644)
    init_db(f"sqlite:///{path}").dispose()
    assert _mode(path) == 0o600


# ------------------------------------------------------------------------ D12: delete erases
def _traces(code: str, seeds: list[int]) -> list[bytes]:
    """Byte patterns of the code (UTF-8 and numpy's UTF-32) and the seeds (text, uint32, int64)."""
    out = [code.encode(), code.encode("utf-32-le")]
    for s in seeds:
        out += [str(s).encode(), struct.pack("<q", s), struct.pack("<I", s)]
    return out


def _files_with_traces(root: Path, patterns: list[bytes]) -> list[str]:
    found = []
    for p in root.rglob("*"):
        hay = p.name.encode()
        if p.is_file():
            hay += p.read_bytes()
        if any(t in hay for t in patterns):
            found.append(str(p.relative_to(root)))
    return found


def _fake_models(models: Path, code: str, seed: int) -> Path:
    """What prepare_robot_models leaves: pecan.pt, segma.pt, meta.json (tiny stand-ins)."""
    folder = models / "robot" / code
    folder.mkdir(parents=True)
    for m in ("pecan", "segma"):
        (folder / f"{m}.pt").write_bytes(b"weights trained on " + code.encode())
    (folder / "meta.json").write_text(json.dumps({"participant": code, "seed": seed}))
    return folder


@pytest.fixture()
def two_participants(tmp_path: Path, monkeypatch, run):
    from study import models as study_models
    from study.models import cache as model_cache
    from study.datasets.robot import participant_seed

    models = tmp_path / "models"
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(models))
    url = f"sqlite:///{tmp_path / 'study.sqlite'}"
    for code in ("P07", "P08"):
        assert run("participants", "add", code, "--study", "robot", "--url", url)[0] == 0
        assert run("data", "robot", "--participant", code, "--out", tmp_path / "sets" / f"robot_{code}.npz")[0] == 0
        _fake_models(models, code, participant_seed(code))
    model_cache._CACHE[("robot", "P07")] = object()  # loaded resources of the running app
    model_cache._CACHE[("robot", "P08")] = object()
    yield url, models, tmp_path
    study_models.clear_cache()


def test_delete_removes_models_data_set_and_cache_of_that_participant_only(run, two_participants) -> None:
    from study import models as study_models
    from study.models import cache as model_cache
    from study.datasets.robot import participant_seed

    url, models, tmp = two_participants
    engine = init_db(url)
    seeds = [study_sessions.find_session(engine, "P07", "robot").seed, participant_seed("P07")]
    engine.dispose()
    assert study_models.robot_models_ready("P07")
    code, out, err = run("participants", "delete", "P07", "--yes", "--also", tmp / "sets" / "robot_P07.npz",
                         "--url", url)
    assert code == 0, err
    assert "removed" in out and "robot_P07.npz" in out
    assert not study_models.robot_models_ready("P07")
    assert ("robot", "P07") not in model_cache._CACHE and ("robot", "P08") in model_cache._CACHE
    assert _files_with_traces(models, _traces("P07", seeds)) == []
    assert _files_with_traces(tmp / "sets", _traces("P07", seeds)) == []
    assert study_models.robot_models_ready("P08") and (tmp / "sets" / "robot_P08.npz").is_file()
    # re-registering the code starts from nothing: no models to reuse
    assert run("participants", "add", "P07", "--study", "robot", "--url", url)[0] == 0
    assert not study_models.robot_models_ready("P07")


def test_delete_needs_confirmation_and_keeps_everything_without_it(run, one_line_error, two_participants) -> None:
    from study import models as study_models

    url, _, _ = two_participants
    one_line_error(run("participants", "delete", "P07", "--url", url), "pass --yes to confirm")
    assert study_models.robot_models_ready("P07")
    assert "P07" in list(read_tables(url)["participants"]["code"])


def test_delete_erases_files_left_by_an_earlier_database_only_delete(run, two_participants) -> None:
    """The console's "Delete data" removed only rows: the CLI can still erase the files."""
    from study import models as study_models

    url, _, _ = two_participants
    engine = init_db(url)
    enrollment.delete_participant(engine, "P07", now=utcnow())
    engine.dispose()
    code, out, err = run("participants", "delete", "P07", "--yes", "--url", url)
    assert code == 0 and "no database rows" in out, err
    assert not study_models.robot_models_ready("P07")


def test_database_keeps_no_row_with_the_code_or_seed(run, two_participants) -> None:
    url, _, _ = two_participants
    engine = init_db(url)
    seed = study_sessions.find_session(engine, "P07", "robot").seed
    engine.dispose()
    assert run("participants", "delete", "P07", "--yes", "--url", url)[0] == 0
    leftovers = []
    for name, frame in read_tables(url).items():
        for row in frame.itertuples(index=False):
            text = " ".join(map(str, row))
            if "P07" in text or str(seed) in text:
                leftovers.append((name, text))
    assert leftovers == []  # the participant_deleted event keeps the number of sessions only


def test_erase_refuses_a_code_that_names_another_folder(tmp_path: Path) -> None:
    from study.privacy import erase_participant_files

    (tmp_path / "keep").mkdir()
    for code in ("..", "../keep", "P01/../..", "P01\n"):
        with pytest.raises(ValueError, match="invalid participant code"):
            erase_participant_files(code, tmp_path / "models")
    assert (tmp_path / "keep").is_dir()
