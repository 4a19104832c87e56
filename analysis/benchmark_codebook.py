"""The codebook of the benchmark result CSVs (`results/*.csv`): every column and every metric.

`codebook()` is the table written as `benchmark_codebook.csv` next to the report and committed as
`results/codebook.csv` (a test keeps the two equal and checks that every column and metric found
in `results/*.csv` is described). Definitions follow `pecan.metrics` and docs/benchmark.md.
"""

from __future__ import annotations

import pandas as pd

CODEBOOK_COLUMNS = ["kind", "name", "type", "unit", "direction", "description"]

COLUMNS: tuple[tuple[str, str, str, str], ...] = (
    ("env", "text", "", "environment: driving (highway-env) or robot (pybullet)"),
    ("method", "text", "", "pecan, ours-l, ours-x (ablations), segma, jointvae-low, jointvae-high"),
    ("run", "integer", "", "0-based run index; with --runs R the runs are 0..R-1"),
    ("seed", "integer", "", "seed of the run (= run index): random demos of the training set and "
     "model initialisation; the same seeds for every method, so runs are paired (blocked) by seed"),
    ("style_dim", "integer", "", "sweep files only: dimension of PECAN's canonical style space"),
    ("n_demos", "integer", "", "sweep files only: number of training demos (8 extremes + random)"),
    ("metric", "text", "", "metric name (rows below)"),
    ("value", "float", "see metric", "the metric's value for this (method, run[, setting])"),
)

METRICS: tuple[tuple[str, str, str, str], ...] = (
    ("task_accuracy", "fraction, 0-1", "higher is better",
     "share of the 352 trajectories whose latent task matches the true task under the best "
     "one-to-one matching of latent ids to tasks"),
    ("trajectory_error", "m²", "lower is better",
     "mean squared reconstruction error over trajectories, steps and dimensions (positions in m)"),
    ("inconsistency", "latent units", "lower is better",
     "mean latent distance between trajectories of the same commanded style in different tasks "
     "(PECAN's space is [-1, 1]^d; baselines' latents are unbounded)"),
    ("monotonicity", "|Spearman rho|, 0-1", "higher is better",
     "|Spearman| between pairwise measured-style distances (km/h, ft; min-max normalised) and "
     "pairwise latent distances"),
    ("disentanglement", "mean |Pearson r|, 0-1", "higher is better",
     "mean |Pearson r| of latent with style dimensions under the best one-to-one alignment"),
    ("inconsistency_rel", "ratio, 1 = chance", "lower is better",
     "inconsistency / mean latent distance over all pairs: scale-free consistency"),
)


def metric_unit(metric: str) -> str:
    """The unit of `metric` ('' when the codebook does not know it)."""
    return {m: unit for m, unit, _, _ in METRICS}.get(metric, "")


def codebook() -> pd.DataFrame:
    """One row per CSV column and per metric: kind, name, type, unit, direction, description."""
    rows = [("column", name, kind, unit, "", text) for name, kind, unit, text in COLUMNS]
    rows += [("metric", name, "float", unit, direction, text)
             for name, unit, direction, text in METRICS]
    return pd.DataFrame(rows, columns=CODEBOOK_COLUMNS)
