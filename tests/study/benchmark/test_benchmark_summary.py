"""Benchmark summaries: mean ± SE, ANOVA, Tukey pairs and the paper's directions on a made-up CSV."""

from __future__ import annotations

import numpy as np
import pandas as pd

from study.benchmark.summary import check_directions, load_results, mean_se, report_markdown


def _csv(tmp_path):
    rng = np.random.default_rng(0)
    rows = []
    centre = {"pecan": (1.0, 0.8), "ours-l": (0.6, 0.3), "segma": (1.0, 0.3)}
    for method, (acc, mono) in centre.items():
        for run in range(10):
            # today's names: the paper's monotonicity and ours, scaled (a file with `monotonicity`
            # alone is read as one written before the rename, its monotonicity the scaled one)
            for metric, mu in (("task_accuracy", acc), ("monotonicity", mono), ("monotonicity_scaled", mono)):
                value = mu if metric == "task_accuracy" and mu == 1.0 else mu + 0.05 * rng.standard_normal()
                rows.append(dict(env="driving", method=method, run=run, seed=run, metric=metric, value=value))
    path = tmp_path / "r.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def test_directions_and_tables(tmp_path) -> None:
    df = load_results(_csv(tmp_path))
    stats = mean_se(df).set_index(["method", "metric"])
    assert stats.loc[("pecan", "task_accuracy"), "mean"] == 1.0 and stats.loc[("pecan", "task_accuracy"), "se"] == 0
    verdicts = {c["direction"]: c["reproduced"] for c in check_directions(df)}
    assert verdicts["task_accuracy: pecan not significantly different from segma"]
    assert verdicts["task_accuracy: pecan higher than ours-l"]
    assert verdicts["monotonicity: pecan higher than segma"]
    text = report_markdown(df, "pecan-study benchmark ...")
    assert "F(2, 27)" in text and "pecan > segma" in text and "```bash" in text
