"""The committed results come from today's code: every file's sidecar has today's code
fingerprint, and run 0 of each method of each main file, retrained here, gives its rows.

Slow (one model per method and environment, minutes). Rows are compared bit for bit when this
host has the CPU model and BLAS kernel choice the file records; on another CPU the last bits of
float results may differ (`docs/benchmark.md`), so the rows are compared to a relative 1e-6 and
a file that does not record its CPU is skipped with a message. `make results` rebuilds every
stale file (`python -m study.benchmark.rebuild status` lists them).
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import pytest

from study.benchmark import store
from study.benchmark.rebuild import result_files

RESULTS = Path(__file__).resolve().parents[3] / "results"
OTHER_CPU_RTOL = 1e-6
FILES = result_files(RESULTS)
MAIN = [f for f in FILES if f.config.get("style_dims") is None and f.config.get("n_demos") is None
        and f.csv.parent == RESULTS]


@pytest.mark.slow
def test_every_committed_result_has_todays_code_fingerprint() -> None:
    today = store.code_fingerprint()
    stale = [f"{f.csv.relative_to(RESULTS)} (commit {f.commit})" for f in FILES if not f.is_fresh(today)]
    assert not stale, f"{len(stale)} result files were made by other code: {', '.join(stale)}; run `make results`"


def _same_cpu(versions: dict) -> bool:
    return (versions.get("cpu") == store.cpu_model()
            and versions.get("openblas_coretype", "") == os.environ.get("OPENBLAS_CORETYPE", ""))


@pytest.mark.slow
@pytest.mark.parametrize("result", MAIN, ids=lambda f: f.csv.stem)
def test_run_0_of_every_method_reproduces_its_committed_rows(result) -> None:
    from study.benchmark.envs import available_envs
    from study.benchmark.runner import Job, run_job

    if not result.cpu:
        pytest.skip(f"{result.csv.name} does not record the CPU that made it (commit {result.commit}); "
                    "rebuild it with `make results`")
    with result.csv.open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["run"] == "0"]
    cfg = result.benchmark_config()
    provider = available_envs()[cfg.env]
    exact = _same_cpu(result.versions)
    for method in cfg.methods:
        stored = {r["metric"]: float(r["value"]) for r in rows if r["method"] == method}
        got = run_job(provider, Job(method, 0, cfg.base_seed, profile=cfg.profile))
        assert got.error is None, got.error
        mine = {m: got.metrics[m] for m in stored}
        if exact:
            assert mine == stored, f"{method} run 0 differs from {result.csv.name} on the CPU that made it"
        else:
            assert mine == pytest.approx(stored, rel=OTHER_CPU_RTOL, nan_ok=True), (
                f"{method} run 0 differs beyond {OTHER_CPU_RTOL} from {result.csv.name}, made on {result.cpu}")
