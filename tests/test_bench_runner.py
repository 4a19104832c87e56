"""`benchmarks/speed/run.py`, the runner of `make bench`: which benchmarks it runs, and that it stops
at the first failure (tried on planted benchmarks, not the real ones: those take minutes)."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _runner() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_runner", ROOT / "benchmarks" / "speed" / "run.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_it_knows_every_speed_benchmark_and_finds_one_by_any_name(capsys: pytest.CaptureFixture[str]) -> None:
    run = _runner()
    files = sorted((ROOT / "benchmarks" / "speed").glob("bench_*.py"))
    assert list(run.benchmarks().values()) == files and len(files) >= 10
    db = ROOT / "benchmarks" / "speed" / "bench_db.py"
    assert run.select(["db"], run.benchmarks()) == run.select(["bench_db.py"], run.benchmarks()) == [db]
    with pytest.raises(SystemExit, match="no speed benchmark nope, bench_x"):
        run.select(["db", "nope", "bench_x"], run.benchmarks())
    assert run.main(["--list"]) == 0
    listed = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in listed] == [p.stem.removeprefix("bench_") for p in files]
    assert any(line.startswith("db ") and "Latency" in line for line in listed)


def test_it_stops_at_the_first_failure_and_passes_arguments_to_one(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    run = _runner()
    folder = tmp_path / "benchmarks" / "speed"
    folder.mkdir(parents=True)
    (folder / "bench_a.py").write_text('"""A."""\nimport sys\nopen("a.txt", "w").write(" ".join(sys.argv[1:]))\n')
    (folder / "bench_b.py").write_text('"""B fails."""\nraise SystemExit(3)\n')
    (folder / "bench_c.py").write_text('"""C."""\nopen("c.txt", "w").write("ran")\n')
    monkeypatch.setattr(run, "HERE", folder)
    monkeypatch.setattr(run, "ROOT", tmp_path)
    assert run.main([]) == 3
    assert (tmp_path / "a.txt").read_text() == "" and not (tmp_path / "c.txt").exists()  # run from the root
    assert run.main(["a", "--", "--runs", "2"]) == 0
    assert (tmp_path / "a.txt").read_text() == "--runs 2"
    with pytest.raises(SystemExit, match="one benchmark"):
        run.main(["a", "c", "--", "--runs", "2"])
