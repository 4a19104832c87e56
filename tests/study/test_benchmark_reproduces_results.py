"""The committed driving results come from this code: run 0 of PECAN, retrained, gives its rows.

Slow (one PECAN model on the 352-trajectory driving set, ~20 s; the data set is built on first
use). It fails when a change to `pecan` alters what PECAN computes under a seed without the
benchmark being run again (results/driving.csv and its sidecar then have to be regenerated).
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

RESULTS = Path(__file__).resolve().parents[2] / "results" / "driving.csv"


@pytest.mark.slow
def test_run_0_of_pecan_reproduces_its_rows_of_results_driving_csv() -> None:
    from study.benchmark.envs import DrivingProvider
    from study.benchmark.runner import Job, run_job

    with RESULTS.open() as fh:
        stored = {r["metric"]: float(r["value"]) for r in csv.DictReader(fh)
                  if r["method"] == "pecan" and r["run"] == "0" and "style_dim" not in r}
    assert stored, f"{RESULTS} has no pecan run 0"
    result = run_job(DrivingProvider(), Job("pecan", 0, 0))
    assert result.error is None, result.error
    assert {m: result.metrics[m] for m in stored} == stored  # bit for bit, every metric
