"""Bad input at every door of the command line: one line `error: ...`, exit status 1, no traceback,
nothing written (D7, D9 of issue 19 and the audit's table of bad arguments).

Each row: an id, the arguments ({url}: an initialised database with participant P01 and one open
target {target}; {tmp}: a scratch folder; {long}: a 5,000-character name) and a phrase the one
error line must contain.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from db import enrollment, recording
from db.models import utcnow
from db.values import NewTarget
from db.export import read_tables
from db.session import init_db

LONG = "a" * 5000

BAD_INPUTS = [
    # participant codes (D7): `$` accepted a trailing newline
    ("code-newline", ["participants", "add", "P02\n", "--study", "robot", "--url", "{url}"],
     "invalid participant code 'P02\\n'"),
    ("code-crlf", ["participants", "add", "P02\r\n", "--study", "robot", "--url", "{url}"],
     "invalid participant code"),
    ("code-space", ["participants", "add", "Jane Doe", "--study", "robot", "--url", "{url}"],
     "invalid participant code 'Jane Doe'"),
    ("code-too-long", ["participants", "add", "P" * 65, "--study", "robot", "--url", "{url}"],
     "invalid participant code"),
    ("withdraw-newline", ["participants", "withdraw", "P01\n", "--url", "{url}"],
     "invalid participant code 'P01\\n'"),
    ("delete-traversal", ["participants", "delete", "../P01", "--yes", "--url", "{url}"],
     "invalid participant code '../P01'"),
    ("data-robot-code", ["data", "robot", "--participant", "P01\n", "--out", "{tmp}/r.npz"],
     "invalid participant code"),
    # numbers range-checked before the database (D9)
    ("seed-huge", ["participants", "add", "P09", "--study", "robot", "--seed", "99999999999999999999",
                   "--url", "{url}"], "--seed must be <= 2147483647"),
    ("seed-negative", ["participants", "add", "P09", "--study", "robot", "--seed", "-1", "--url", "{url}"],
     "--seed must be >= 0"),
    ("target-id-huge", ["db", "add-attempt", "99999999999999999999", "--kind", "click", "--latent", "0.1",
                        "--url", "{url}"], "target id must be <= 2147483647"),
    ("target-id-zero", ["db", "add-attempt", "0", "--kind", "click", "--latent", "0.1", "--url", "{url}"],
     "target id must be >= 1"),
    ("choice-range", ["db", "add-attempt", "{target}", "--kind", "query", "--query", "1,2", "--choice", "7",
                      "--url", "{url}"], "--choice must be <= 1"),
    ("query-fraction", ["db", "add-attempt", "{target}", "--kind", "query", "--query", "1.5,2", "--choice",
                        "0", "--url", "{url}"], "--query must be 2 integers"),
    ("query-huge", ["db", "add-attempt", "{target}", "--kind", "query", "--query", "1,99999999999999999999",
                    "--choice", "0", "--url", "{url}"], "--query must be <= 2147483647"),
    ("latent-nan", ["db", "add-attempt", "{target}", "--kind", "click", "--latent", "nan", "--url", "{url}"],
     "--latent must be finite numbers"),
    ("style-error-inf", ["db", "add-attempt", "{target}", "--kind", "click", "--latent", "0.1",
                         "--style-error", "inf", "--url", "{url}"], "--style-error must be a finite number"),
    ("data-robot-seed", ["data", "robot", "--participant", "P01", "--out", "{tmp}/r.npz", "--seed", "-3"],
     "--seed must be in 0..4294967295"),
    ("benchmark-runs-huge", ["benchmark", "--runs", "99999999999999999999", "--out", "{tmp}/b.csv"],
     "--runs must be <= 10000"),
    # paths the file system refuses (D9)
    ("db-init-long-path", ["db", "init", "--url", "sqlite:///{tmp}/{long}/x.sqlite"],
     "cannot use the database path"),
    ("db-info-long-path", ["db", "info", "--url", "sqlite:///{tmp}/{long}.sqlite"],
     "cannot use the database path"),
    ("add-long-path", ["participants", "add", "P05", "--study", "robot", "--url", "sqlite:///{tmp}/{long}"],
     "cannot use the database path"),
    ("report-long-path", ["report", "--url", "sqlite:///{tmp}/{long}", "--out", "{tmp}/rep"],
     "cannot use the database path"),
    ("pilot-long-path", ["pilot", "--protocol", "robot", "--participants", "1", "--no-report",
                         "--url", "sqlite:///{tmp}/{long}"], "cannot use the database path"),
    ("export-long-out", ["db", "export", "--out", "{tmp}/{long}", "--url", "{url}"],
     "cannot create export folder"),
    ("data-driving-long-out", ["data", "driving", "--out", "{tmp}/{long}.npz"], "File name too long"),
    ("data-robot-long-out", ["data", "robot", "--participant", "P01", "--out", "{tmp}/{long}.npz"],
     "File name too long"),
    ("import-long-name", ["data", "robot", "--participant", "P01", "--out", "{tmp}/r.npz",
                          "--import-pour", "{tmp}/{long}.csv", "--import-pour", "{tmp}/{long}.csv"],
     "File name too long"),
    # recorded demonstrations that are not what they claim (D9): the file and the reason
    ("npz-truncated", ["data", "robot", "--participant", "P01", "--out", "{tmp}/r.npz",
                       "--import-pour", "{tmp}/truncated.npz", "--import-pour", "{tmp}/truncated.npz"],
     "truncated.npz: not a readable .npz file"),
    ("npz-bad-header", ["data", "robot", "--participant", "P01", "--out", "{tmp}/r.npz",
                        "--import-pour", "{tmp}/header.npz", "--import-pour", "{tmp}/header.npz"],
     "header.npz: not a readable .npz file (damaged array data"),
    ("npz-pickle", ["data", "robot", "--participant", "P01", "--out", "{tmp}/r.npz",
                    "--import-pour", "{tmp}/pickle.npz", "--import-pour", "{tmp}/pickle.npz"],
     "pickle.npz: not a readable .npz file (Object arrays cannot be loaded"),
    ("npz-bomb", ["data", "robot", "--participant", "P01", "--out", "{tmp}/r.npz",
                  "--import-pour", "{tmp}/bomb.npz", "--import-pour", "{tmp}/bomb.npz"],
     "bomb.npz: the arrays are"),
    ("csv-binary", ["data", "robot", "--participant", "P01", "--out", "{tmp}/r.npz",
                    "--import-pour", "{tmp}/binary.csv", "--import-pour", "{tmp}/binary.csv"],
     "binary.csv: not a UTF-8 text CSV file"),
    ("csv-nul", ["data", "robot", "--participant", "P01", "--out", "{tmp}/r.npz",
                 "--import-pour", "{tmp}/nul.csv", "--import-pour", "{tmp}/nul.csv"], "nul.csv"),
    ("csv-too-big", ["data", "robot", "--participant", "P01", "--out", "{tmp}/r.npz",
                     "--import-pour", "{tmp}/big.csv", "--import-pour", "{tmp}/big.csv"],
     "big.csv: the file is 16777217 bytes; the import limit is 16777216"),
    ("csv-too-many-rows", ["data", "robot", "--participant", "P01", "--out", "{tmp}/r.npz",
                           "--import-pour", "{tmp}/rows.csv", "--import-pour", "{tmp}/rows.csv"],
     "rows.csv: more than 100000 samples"),
]


def _bad_files(tmp: Path) -> None:
    """The damaged recordings the table imports."""
    (tmp / "truncated.npz").write_bytes(b"PK\x03\x04" + b"\x00" * 20)
    t = np.linspace(0, 1, 5)
    np.savez(tmp / "ok.npz", t=t, q=np.zeros((5, 6)))
    data = (tmp / "ok.npz").read_bytes()
    (tmp / "truncated.npz").write_bytes(data[: len(data) // 2])
    with zipfile.ZipFile(tmp / "header.npz", "w") as z:  # a zip whose arrays are not .npy data
        z.writestr("t.npy", b"\x93NUMPY\x01\x00\x10\x00{'descr': <f8', (}   \n")
        z.writestr("q.npy", b"junk")
    np.savez(tmp / "pickle.npz", t=np.array([0.0, 1.0]), q=np.array([object(), None], dtype=object))
    with zipfile.ZipFile(tmp / "bomb.npz", "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("t.npy", b"\x00" * (17 * 1024 * 1024))  # 17 MB of zeros, ~17 kB compressed
    (tmp / "binary.csv").write_bytes(bytes(range(256)) * 4)
    (tmp / "nul.csv").write_bytes(b"t,q1,q2,q3,q4,q5,q6\n0,\x000,0,0,0,0,0\n")
    with (tmp / "big.csv").open("wb") as fh:  # sparse: 16 MB + 1 byte without using the disk
        fh.truncate(16 * 1024 * 1024 + 1)
    row = "0,0,0,0,0,0,0\n"
    (tmp / "rows.csv").write_text("t,q1,q2,q3,q4,q5,q6\n" + row * 100_001)


@pytest.fixture()
def world(tmp_path: Path) -> dict[str, str]:
    url = f"sqlite:///{tmp_path / 'study.sqlite'}"
    engine = init_db(url)
    enrollment.ensure_study(engine, "robot", "Study 1", ["pecan", "segma"], now=utcnow())
    reg = enrollment.register_participant(engine, "P01", "robot", now=utcnow())
    block = recording.start_block(engine, reg.session_id, "pecan", 0, "test", now=utcnow())
    target = recording.add_target(engine, block, NewTarget(index=0, task="place_cup", style=(10.0,), tolerance=(3.0,), limit=3, preview_allowed=True), now=utcnow())
    engine.dispose()
    _bad_files(tmp_path)
    return {"url": url, "tmp": str(tmp_path), "long": LONG, "target": str(target)}


def _snapshot(url: str) -> dict[str, int]:
    return {name: len(frame) for name, frame in read_tables(url).items()}


@pytest.mark.parametrize(("args", "needle"), [row[1:] for row in BAD_INPUTS], ids=[row[0] for row in BAD_INPUTS])
def test_bad_input_is_one_clear_line_and_writes_nothing(run, one_line_error, world, args, needle) -> None:
    before = _snapshot(world["url"])
    files_before = sorted(p.name for p in Path(world["tmp"]).iterdir())
    one_line_error(run(*[a.format(**world) for a in args]), needle)
    assert _snapshot(world["url"]) == before
    assert sorted(p.name for p in Path(world["tmp"]).iterdir()) == files_before


def test_trailing_newline_code_is_not_registered_then_unreachable(run, world) -> None:
    """The audit's D7 sequence: `add $'P02\\n'` succeeded, then `withdraw P02` found nobody."""
    assert run("participants", "add", "P02\n", "--study", "robot", "--url", world["url"])[0] == 1
    assert run("participants", "add", "P02", "--study", "robot", "--url", world["url"])[0] == 0
    assert run("participants", "withdraw", "P02", "--url", world["url"])[0] == 0
