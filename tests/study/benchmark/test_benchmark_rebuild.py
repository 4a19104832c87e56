"""`python -m study.benchmark.rebuild`: finds every committed result, says which are stale, and
rebuilds a file from its own sidecar's arguments into the same rows."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from study.benchmark import store
from study.benchmark.rebuild import main, rebuild, result_files, status_lines
from study.benchmark.runner import BenchmarkConfig, run_benchmark
from study.benchmark.synthetic import SyntheticProvider

TINY = SyntheticProvider(n_a=4, n_b=3, length=10)
CFG = BenchmarkConfig(env="synthetic", methods=("segma",), runs=2, max_steps=20)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return sorted(csv.DictReader(fh), key=lambda r: (r["method"], r["run"], r["metric"]))


def _results(tmp_path: Path) -> Path:
    root = tmp_path / "results"
    run_benchmark(CFG, TINY, root / "synthetic.csv")
    run_benchmark(BenchmarkConfig(env="synthetic", methods=("segma",), runs=1, max_steps=20, profile="paper"),
                  TINY, root / "paper" / "synthetic.csv")
    (root / "claims").mkdir()
    (root / "claims" / "x.csv").write_text("not a result\n")
    (root / "notes.csv").write_text("a,b\n1,2\n")  # no sidecar: not a benchmark result
    return root


def test_finds_every_result_with_its_sidecar_and_says_which_are_stale(tmp_path) -> None:
    root = _results(tmp_path)
    files = result_files(root)
    assert [f.csv.relative_to(root).as_posix() for f in files] == ["paper/synthetic.csv", "synthetic.csv"]
    assert files[0].benchmark_config().profile == "paper" and files[1].benchmark_config() == CFG
    assert files[1].cpu == store.cpu_model()
    lines = status_lines(files, root)
    assert all(line.startswith("fresh") for line in lines) and "CPU " + store.cpu_model() in lines[1]
    assert all(line.startswith("STALE") for line in status_lines(files, root, fingerprint="other code"))


def test_rebuild_reruns_a_file_from_its_own_arguments_into_the_same_rows(tmp_path) -> None:
    root = _results(tmp_path)
    before = _rows(root / "synthetic.csv")
    header = (root / "synthetic.csv").read_text().splitlines()[0]
    (root / "synthetic.csv").write_text(header + "\n")  # rows lost: only a rerun brings them back
    side = json.loads(store.sidecar_path(root / "synthetic.csv").read_text())
    side["versions"]["code_fingerprint"] = "old"
    store.write_sidecar(root / "synthetic.csv", side)
    stale = [f for f in result_files(root) if not f.is_fresh(store.code_fingerprint())]
    assert [f.csv.name for f in stale] == ["synthetic.csv"]
    assert rebuild(stale, envs={"synthetic": TINY}, echo=lambda *_: None) == []
    assert _rows(root / "synthetic.csv") == before
    assert all(f.is_fresh(store.code_fingerprint()) for f in result_files(root))


def test_status_exits_non_zero_when_a_file_is_stale_and_names_a_missing_folder(tmp_path, capsys) -> None:
    root = _results(tmp_path)
    assert main(["status", "--results", str(root)]) == 0
    side = json.loads(store.sidecar_path(root / "synthetic.csv").read_text())
    side["versions"]["code_fingerprint"] = "old"
    store.write_sidecar(root / "synthetic.csv", side)
    assert main(["status", "--results", str(root)]) == 1
    assert "2 result files, 1 stale (`make results` rebuilds them)" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["status", "--results", str(tmp_path / "nowhere")])
    assert f"results folder {tmp_path / 'nowhere'} does not exist" in capsys.readouterr().err
