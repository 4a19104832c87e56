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
    ("profile", "text", "", "benchmark profile the rows were trained under: ours (today's methods, the "
     "default) or paper (each method as its paper or reference code trains it); files without the "
     "column: ours"),
    ("method", "text", "", "pecan, pecan-no-corners (without the declared corners), pecan-paper (the "
     "paper's losses on our schedule), ours-l, ours-x (ablations), segma, jointvae-low, jointvae-high"),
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
     "the paper's definition: |Spearman| between pairwise measured-style distances in the styles' "
     "own units (km/h, ft) and pairwise latent distances. Files without monotonicity_scaled were "
     "written before the rename: there `monotonicity` is the scaled one and `monotonicity_raw` this "
     "one, and the analysis reads them so"),
    ("monotonicity_scaled", "|Spearman rho|, 0-1", "higher is better",
     "ours, not the paper's: as monotonicity with each style dimension min-max normalised before "
     "the distances"),
    ("disentanglement", "mean |Pearson r|, 0-1", "higher is better",
     "mean |Pearson r| of latent with style dimensions under the best one-to-one alignment"),
    ("inconsistency_rel", "ratio, 1 = chance", "lower is better",
     "inconsistency / mean latent distance over all pairs: scale-free consistency"),
    # written by the benchmark runner from main's commit f5de189 on (pecan.metrics, pecan.decoded)
    ("monotonicity_raw", "|Spearman rho|, 0-1", "higher is better",
     "old files only (before the rename): the paper's monotonicity; read as `monotonicity`"),
    ("decoded_agreement", "fraction, 0-1", "higher is better",
     "share of latent grid points whose decoded styles agree across tasks within the study's "
     "tolerance on every style dimension"),
    ("decoded_monotonicity", "|Spearman rho|, 0-1", "higher is better",
     "minimum over tasks of |Spearman| between latent and decoded-style distances on the grid"),
    ("decoded_line_monotone", "fraction, 0-1", "higher is better",
     "minimum over tasks of the share of axis-aligned grid lines along which the aligned style "
     "changes monotonically"),
    ("decoded_coverage", "fraction, 0-1", "higher is better",
     "mean over tasks of the share of cells of the demonstrated style box reached by a decoded point"),
    ("decoded_out_of_range", "fraction, 0-1", "lower is better",
     "share of decoded styles outside the demonstrated range by more than the tolerance"),
    ("decoded_missing", "count", "lower is better",
     "decoded (point, task) pairs that could not be measured (counted as misses)"),
)

# per style dimension k (0-based): decoded_spread_median_<k>, decoded_spread_p90_<k>
PATTERNS: tuple[tuple[str, str, str, str], ...] = (
    ("decoded_spread_median_<k>", "style units of dimension k (driving: km/h, ft)", "lower is better",
     "median over grid points of the cross-task spread (max - min over tasks) of style dimension k"),
    ("decoded_spread_p90_<k>", "style units of dimension k (driving: km/h, ft)", "lower is better",
     "90th percentile over grid points of the cross-task spread of style dimension k"),
)


def _pattern(metric: str) -> str | None:
    for name, *_ in PATTERNS:
        if metric.startswith(name[: -len("<k>")]) and metric[len(name) - 3:].isdigit():
            return name
    return None


def metric_unit(metric: str) -> str:
    """The unit of `metric` ('' when the codebook does not know it)."""
    units = {m: unit for m, unit, _, _ in (*METRICS, *PATTERNS)}
    return units.get(metric) or units.get(_pattern(metric) or "", "")


def described(metric: str) -> bool:
    """True when the codebook describes `metric` (by name or by a per-dimension pattern)."""
    return metric in {m for m, *_ in METRICS} or _pattern(metric) is not None


def codebook() -> pd.DataFrame:
    """One row per CSV column and per metric: kind, name, type, unit, direction, description."""
    rows = [("column", name, kind, unit, "", text) for name, kind, unit, text in COLUMNS]
    rows += [("metric", name, "float", unit, direction, text)
             for name, unit, direction, text in (*METRICS, *PATTERNS)]
    return pd.DataFrame(rows, columns=CODEBOOK_COLUMNS)
