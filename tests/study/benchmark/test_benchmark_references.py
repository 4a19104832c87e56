"""Reference rows (floors and ceiling) beside the benchmark tables."""

from __future__ import annotations

import pandas as pd
import pytest

from study.benchmark.references import REFERENCES, reference_metrics, reference_rows
from study.benchmark.summary import summary_markdown
from study.benchmark.synthetic import SyntheticProvider

ENV = SyntheticProvider()


def test_the_true_style_is_the_ceiling_and_the_random_latent_the_floor() -> None:
    data = ENV.load()
    true = reference_metrics("ref: true style", data, ENV, seed=0)
    assert true["task_accuracy"] == 1.0 and true["monotonicity"] == pytest.approx(1.0)
    assert true["inconsistency"] == pytest.approx(0.0, abs=1e-12)
    assert true["decoded_agreement"] == 1.0 and true["decoded_coverage"] == 1.0
    rnd = reference_metrics("ref: random latent", data, ENV, seed=0)
    assert abs(rnd["monotonicity"]) < 0.1 and 0.3 < rnd["task_accuracy"] < 0.7
    assert 0.6 < rnd["inconsistency_rel"] < 1.2  # same-style pairs no closer than arbitrary ones


def test_the_corner_latent_shows_how_high_a_trivial_answer_scores() -> None:
    corner = reference_metrics("ref: corner latent", ENV.load(), ENV, seed=0)
    # a quadrant-only latent is perfectly consistent across tasks and far from monotone-free:
    assert corner["decoded_agreement"] == 1.0 and corner["decoded_coverage"] == 0.25
    assert 0.5 < corner["monotonicity"] < 0.9


def test_reference_rows_are_long_format_and_join_the_summary_table() -> None:
    refs = reference_rows(ENV, runs=3)
    assert set(refs["method"]) == set(REFERENCES) and refs["run"].nunique() == 3
    results = pd.DataFrame([{"env": "synthetic", "method": "pecan", "run": r, "seed": r, "metric": m,
                             "value": 0.8} for r in range(3) for m in ("monotonicity", "trajectory_error")])
    table = summary_markdown(results, ("monotonicity", "trajectory_error"), refs)
    assert "| *ref: true style* | 3 | 1.000 | — |" in table
    assert table.index("| pecan |") < table.index("*ref: random latent*")
