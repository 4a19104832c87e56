"""The simulation benchmark: long-format result CSVs -> tests per comparison, env and metric.

One family of groups per comparison: each CSV file is its own comparison (the main `driving.csv`
apart from each sweep file such as `driving_style_dims.csv`), never pooled. Sweep columns between
`seed` and `metric` (e.g. `style_dim`, `n_demos`, as the benchmark runner writes them) make each
(method, sweep setting) its own group, labelled 'pecan (style_dim=2)'.

Every method of a comparison is run with the same seeds, so the runs are paired (blocked) by seed.
Per (comparison, env, metric), with the rule `TEST_RULE`:
- primary: Friedman's test on the complete seeds, and pairwise Wilcoxon signed-rank tests paired
  by seed, Holm-adjusted over every pair of every metric of the metric's family (`METRIC_FAMILIES`,
  declared here, before the data); the Friedman p is Holm-adjusted over the family's metrics;
- beside it, the paper's test: the classic one-way ANOVA (its Tukey HSD is computed on request,
  `paper_tukey`, for the pairs a claims table prints: scipy's studentized range is slow);
- a group with one run takes part in nothing that needs its variance or a second seed: it is
  left out of Friedman (named in `excluded`), its pairs say "not computable", the others still run.
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.benchmark_codebook import metric_unit
from analysis.benchmark_tests import friedman, oneway_anova, signed_rank
from analysis.group_tests import GroupTest, complete_blocks
from analysis.paired import Descriptive, describe
from analysis.stats import Anova, tukey_hsd

COLUMNS = ("env", "method", "run", "seed", "metric", "value")
# Columns that say what made the rows but are not a setting swept within the file: a file holds
# one benchmark profile (the runner resumes a file only under the profile that made it).
IDENTITY_COLUMNS = ("profile",)
CODEBOOK_FILE = "codebook.csv"  # results/codebook.csv describes the CSVs; it is not a result file
# display order (others follow alphabetically)
METHOD_ORDER = ("pecan", "pecan-paper", "pecan-no-corners", "pecan-measured", "ours-l", "ours-x", "segma", "jointvae-low", "jointvae-high")
METRIC_ORDER = ("task_accuracy", "trajectory_error", "inconsistency", "monotonicity", "disentanglement",
                "monotonicity_scaled")
ALPHA = 0.05
# The declared correction families (per comparison and env): the paper's dependent variables
# (§5 and appendix B) and the decoded-grid measures. A metric in no family is its own family (Holm
# over its pairs only) and is exploratory: a second definition of a paper metric
# (monotonicity_scaled, inconsistency_rel) measures the same construct again, and the
# per-dimension decoded spreads are the components of the cross-task agreement, so neither is put
# in a family beside the measure it restates.
METRIC_FAMILIES: dict[str, tuple[str, ...]] = {
    "paper": ("task_accuracy", "trajectory_error", "inconsistency", "monotonicity", "disentanglement"),
    "decoded": ("decoded_agreement", "decoded_monotonicity", "decoded_line_monotone", "decoded_coverage",
                "decoded_out_of_range"),
}
PRIMARY_PAIR_TEST = "Wilcoxon signed-rank, paired by seed"
TEST_RULE = (
    "Primary (blocked: every method is run with the same seeds): Friedman's test on the complete "
    "seeds, then pairwise Wilcoxon signed-rank tests paired by seed; Holm over every pair of every "
    "metric of the metric's family (paper: " + ", ".join(METRIC_FAMILIES["paper"]) + "; decoded: "
    + ", ".join(METRIC_FAMILIES["decoded"]) + "; any other metric is its own family, exploratory) and "
    "Friedman's p Holm over the family's metrics. Beside it, the paper's test: one-way ANOVA. A group "
    "with one run is left out of the tests that need a second seed or its variance."
)
PAIRWISE_COLUMNS = [
    "comparison", "env", "metric", "family", "group1", "group2", "mean1", "mean2", "diff",
    "seed_pairs", "wilcoxon_V", "wilcoxon_p", "primary_test", "primary_p_adj", "note",
]
# Monotonicity: the paper's definition (raw style distances) is `monotonicity`; the min-max scaled
# one is `monotonicity_scaled`. Files written before the rename call the scaled one `monotonicity`
# and the raw one `monotonicity_raw`: `normalise_metric_names` reads them so.
OLD_RAW, SCALED = "monotonicity_raw", "monotonicity_scaled"
# old name -> today's, for a file written before the rename (`is_old_naming`)
METRIC_RENAMES = {"monotonicity": SCALED, OLD_RAW: "monotonicity"}


def is_old_naming(metrics: set[str]) -> bool:
    """Whether a file's metric names are those of before the rename: `monotonicity` without
    `monotonicity_scaled` (files before commit f5de189 lack `monotonicity_raw` too)."""
    return "monotonicity" in metrics and SCALED not in metrics


def _natural(text: str) -> tuple:
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", text))


def ordered(values: list[str] | set[str], preferred: tuple[str, ...]) -> list[str]:
    """`values` with the `preferred` ones (or their sweep variants 'pecan (...)') first in that
    order, then the rest sorted; sweep settings in numeric order (n_demos=8 before 16)."""

    def key(v: str) -> tuple:
        base = v.split(" (")[0]
        return (preferred.index(base) if base in preferred else len(preferred), _natural(v))

    return sorted(set(values), key=key)


def metric_family(metric: str) -> str:
    """The declared correction family of `metric`: 'paper', 'decoded' or the metric itself."""
    for name, metrics in METRIC_FAMILIES.items():
        if metric in metrics:
            return name
    return metric


def holm_adjust(pvalues: np.ndarray | list[float]) -> np.ndarray:
    """Holm step-down adjusted p-values, as R's `p.adjust(p, "holm")`; NaN in, NaN out (not counted)."""
    p = np.asarray(pvalues, dtype=float)
    out = np.full(p.shape, np.nan)
    idx = np.flatnonzero(np.isfinite(p))
    if idx.size == 0:
        return out
    vals = p[idx]
    if np.any((vals < 0) | (vals > 1)):
        raise ValueError("p-values must lie in [0, 1]")
    order = np.argsort(vals, kind="stable")
    m = vals.size
    adj = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * vals[order]))
    res = np.empty(m)
    res[order] = adj
    out[idx] = res
    return out


def normalise_metric_names(df: pd.DataFrame) -> tuple[pd.DataFrame, str | None]:
    """`df` with monotonicity named as today (paper's raw = `monotonicity`, ours = `monotonicity_scaled`).

    A file that has `monotonicity_scaled` is already so. A file without it wrote the scaled one as
    `monotonicity` (and, from commit f5de189 on, the raw one as `monotonicity_raw`): renamed, with a
    note. Returns (data, note or None)."""
    metrics = set(df["metric"].astype(str))
    if not is_old_naming(metrics):
        return df, None
    out = df.assign(metric=df["metric"].astype(str).replace(METRIC_RENAMES))
    if OLD_RAW in metrics:
        return out, "written before the rename: its monotonicity is read as monotonicity_scaled, its monotonicity_raw as monotonicity (the paper's definition)"
    return out, "written before the rename, without the paper's monotonicity: its monotonicity is read as monotonicity_scaled"


@dataclass
class MetricResult:
    """One metric of one environment within one comparison (file), across its groups."""

    env: str
    metric: str
    descriptives: list[Descriptive]
    anova: Anova  # the paper's test (classic one-way ANOVA)
    friedman: GroupTest  # the primary omnibus test (blocked by seed)
    comparison: str = ""
    family: str = ""
    friedman_p_adj: float = math.nan  # Holm over the family's metrics
    excluded: list[str] = field(default_factory=list)  # one-run groups left out of Friedman
    pairwise: pd.DataFrame | None = None  # PAIRWISE_COLUMNS
    values: dict[str, list[float]] = field(default_factory=dict)
    seeds: dict[str, list[int]] = field(default_factory=dict)

    @property
    def k(self) -> int:
        """Number of groups compared."""
        return len(self.descriptives)

    @property
    def omnibus(self) -> GroupTest:
        """The primary between-groups test."""
        return self.friedman

    def pair(self, a: str, b: str) -> pd.Series:
        """The pairwise row of groups `a` and `b` (either order); KeyError when absent."""
        t = self.pairwise
        if t is None:
            raise KeyError((a, b))
        row = t[((t.group1 == a) & (t.group2 == b)) | ((t.group1 == b) & (t.group2 == a))]
        if row.empty:
            raise KeyError((a, b))
        return row.iloc[0]

    def frame(self, groups: list[str] | None = None) -> pd.DataFrame:
        """Long rows (method, seed, value) of `groups` (default every group)."""
        names = groups if groups is not None else list(self.values)
        return pd.DataFrame([(g, s, v) for g in names for s, v in zip(self.seeds[g], self.values[g])],
                            columns=["method", "seed", "value"])


@dataclass
class Benchmark:
    """Every metric result, the files read, and notes about rows or files left out."""

    files: list[str]
    results: list[MetricResult]
    notes: list[str] = field(default_factory=list)

    def pairwise_table(self) -> pd.DataFrame:
        """Every pairwise row of every result (the full tables, written beside the report)."""
        frames = [r.pairwise for r in self.results if r.pairwise is not None and len(r.pairwise)]
        if not frames:
            return pd.DataFrame(columns=PAIRWISE_COLUMNS)
        return pd.concat(frames, ignore_index=True)[PAIRWISE_COLUMNS]

    def result(self, comparison: str, env: str, metric: str) -> MetricResult | None:
        """The result of one (comparison, env, metric), or None."""
        return next((r for r in self.results
                     if (r.comparison, r.env, r.metric) == (comparison, env, metric)), None)


def _sweep_labels(df: pd.DataFrame, sweep: list[str]) -> pd.Series:
    """' (style_dim=2, n_demos=16)' per row from the sweep columns (integers shown without .0)."""

    def show(v: object) -> str:
        return str(int(v)) if isinstance(v, float) and v.is_integer() else str(v)

    return df[sweep].apply(
        lambda r: " (" + ", ".join(f"{c}={show(r[c])}" for c in sweep if pd.notna(r[c])) + ")",
        axis=1,
    ).str.replace(" ()", "", regex=False)


def read_result_file(path: Path) -> tuple[pd.DataFrame | None, list[str]]:
    """One long-format CSV as analysis rows (with `comparison` = the file's stem); (data or None, notes)."""
    notes: list[str] = []
    try:
        df = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        return None, [f"{path.name}: not a readable CSV ({str(exc).splitlines()[0]}); skipped"]
    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        return None, [f"{path.name}: missing column(s) {', '.join(missing)}; skipped"]
    sweep = [c for c in df.columns if c not in COLUMNS and c not in IDENTITY_COLUMNS]
    sweep += [c for c in IDENTITY_COLUMNS if c in df.columns and df[c].nunique(dropna=True) > 1]
    df = df.copy()
    if sweep:  # a sweep (e.g. style_dim, n_demos): each (method, setting) is its own group
        df["method"] = df["method"].astype(str) + _sweep_labels(df, sweep)
    df = df[list(COLUMNS)]
    values = pd.to_numeric(df["value"], errors="coerce")
    bad = int(values.isna().sum())
    if bad:
        notes.append(f"{path.name}: {bad} row(s) with a missing or non-numeric value left out")
    df["value"] = values
    df = df[values.notna()]
    for col in ("env", "method", "metric"):
        df[col] = df[col].astype(str)
    df, renamed = normalise_metric_names(df)
    if renamed:
        notes.append(f"{path.name}: {renamed}")
    df["comparison"] = path.stem
    key = ["env", "method", "run", "metric"]
    dupes = int(df.duplicated(key, keep="last").sum())
    if dupes:
        notes.append(f"{path.name}: {dupes} duplicate (env, method, run, metric) row(s): "
                     "the last one read kept")
        df = df.drop_duplicates(key, keep="last")
    return df, notes


def result_files(directory: Path) -> list[Path]:
    """The result CSVs of `directory` (every *.csv but the codebook), sorted."""
    if not directory.is_dir():
        raise ValueError(f"benchmark directory {directory} does not exist")
    return [p for p in sorted(directory.glob("*.csv")) if p.name != CODEBOOK_FILE]


def read_results(directory: Path) -> tuple[pd.DataFrame, list[str], list[str]]:
    """Concatenate the valid long-format CSVs of `directory`; (data, files used, notes).

    The data carry a `comparison` column: the file's stem (one family per file).
    """
    frames, used, notes = [], [], []
    for path in result_files(Path(directory)):
        df, file_notes = read_result_file(path)
        notes += file_notes
        if df is not None:
            frames.append(df)
            used.append(path.name)
    if not frames:
        return pd.DataFrame(columns=[*COLUMNS, "comparison"]), used, notes
    return pd.concat(frames, ignore_index=True), used, notes


NOT_COMPUTABLE_ONE_RUN = "not computable: one run only"


def _pairwise(comparison: str, env: str, metric: str, wide: np.ndarray, methods: list[str],
              means: dict[str, float], runs: dict[str, int]) -> pd.DataFrame:
    """Seed-paired Wilcoxon per pair (`wide`: seeds x methods, NaN where a run is missing; raw p,
    the family's Holm is applied by `adjust_families`)."""
    family = metric_family(metric)
    out = []
    for (i, a), (j, b) in itertools.combinations(enumerate(methods), 2):
        both = np.isfinite(wide[:, i]) & np.isfinite(wide[:, j])
        note, v, p = "", math.nan, math.nan
        short = [g for g in (a, b) if runs[g] < 2]
        if short:
            note = f"{NOT_COMPUTABLE_ONE_RUN}: {', '.join(short)}"
        else:
            w = signed_rank(wide[both, j], wide[both, i])
            if w.ok:
                v, p = w.statistic, w.p
            elif w.n >= 2 and w.n_nonzero == 0:
                note = f"no difference: equal in all {w.n} seeds"
            else:
                note = f"not computable: {w.message}"
        out.append((comparison, env, metric, family, a, b, means[a], means[b], means[b] - means[a],
                    int(both.sum()), v, p, PRIMARY_PAIR_TEST, math.nan, note))
    return pd.DataFrame(out, columns=PAIRWISE_COLUMNS)


def analyse_metric(comparison: str, env: str, metric: str, rows: pd.DataFrame) -> MetricResult:
    """Every test of one metric of one comparison (`rows`: method, seed, value), before the
    family's correction (`adjust_families`)."""
    methods = ordered(set(rows["method"]), METHOD_ORDER)
    method = rows["method"].to_numpy()
    value = rows["value"].to_numpy(dtype=float)
    seed = rows["seed"].to_numpy()
    groups = {m: value[method == m] for m in methods}
    seeds = {m: seed[method == m].tolist() for m in methods}
    desc = [describe(pd.Series(groups[m]), m) for m in methods]
    runs = {d.method: d.n for d in desc}
    excluded = [m for m in methods if runs[m] < 2]
    anova = oneway_anova([groups[m] for m in methods])
    # seeds x methods (the first run of a seed, as a pivot would keep)
    all_seeds = sorted(set(seed.tolist()))
    row_of = {s: i for i, s in enumerate(all_seeds)}
    wide = np.full((len(all_seeds), len(methods)), np.nan)
    for j, m in enumerate(methods):
        for s, v in zip(reversed(seeds[m]), reversed(groups[m].tolist())):
            wide[row_of[s], j] = v
    keep = [j for j, m in enumerate(methods) if m not in excluded]
    sub = wide[:, keep]
    friedman_result = friedman(sub[np.isfinite(sub).all(axis=1)])
    if excluded and not friedman_result.ok:
        friedman_result = GroupTest(
            "Friedman", math.nan, friedman_result.df1, math.nan, math.nan, friedman_result.k,
            friedman_result.n, f"{friedman_result.message} (left out, one run only: {', '.join(excluded)})")
    means = {d.method: d.mean for d in desc}
    pairwise = _pairwise(comparison, env, metric, wide, methods, means, runs) if len(methods) > 1 else None
    return MetricResult(
        env, metric, desc, anova, friedman_result, comparison, metric_family(metric), math.nan, excluded,
        pairwise, {m: groups[m].tolist() for m in methods}, seeds,
    )


def adjust_families(results: list[MetricResult]) -> None:
    """Holm within each declared family of one (comparison, env): the pairwise Wilcoxon p over every
    pair of every metric of the family, the Friedman p over the family's metrics (in place)."""
    by_family: dict[tuple[str, str, str], list[MetricResult]] = {}
    for r in results:
        by_family.setdefault((r.comparison, r.env, r.family), []).append(r)
    for members in by_family.values():
        omnibus = holm_adjust([r.friedman.p if r.friedman.ok else math.nan for r in members])
        for r, p in zip(members, omnibus):
            r.friedman_p_adj = float(p)
        tables = [r.pairwise for r in members if r.pairwise is not None]
        if not tables:
            continue
        adjusted = holm_adjust(np.concatenate([t["wilcoxon_p"].to_numpy(float) for t in tables]))
        start = 0
        for t in tables:
            t["primary_p_adj"] = adjusted[start:start + len(t)]
            start += len(t)


def analyse_frame(data: pd.DataFrame, notes: list[str] | None = None) -> list[MetricResult]:
    """The tests of every (comparison, env, metric) of `data` (read_results' rows), families adjusted."""
    notes = notes if notes is not None else []
    results = []
    for comparison in sorted(data["comparison"].unique()) if len(data) else []:
        part = data[data["comparison"] == comparison]
        for env in sorted(part["env"].unique()):
            env_data = part[part["env"] == env]
            for metric in ordered(set(env_data["metric"]), METRIC_ORDER):
                rows = env_data[env_data["metric"] == metric]
                if rows["method"].nunique() < 2:  # e.g. decoded metrics exist at the true style dimension only
                    notes.append(f"{comparison}.csv: {metric} ({env}) has values for one group only "
                                 f"({rows['method'].iloc[0]}); nothing to compare, left out")
                    continue
                results.append(analyse_metric(comparison, env, metric, rows))
    adjust_families(results)
    return results


def analyse_benchmark(directory: Path, cache_dir: Path | None = None) -> Benchmark:
    """The tests of every (comparison, env, metric) in the CSVs of `directory` (one family per file).

    `cache_dir`: where each file's analysis is kept by the hash of its content and of this code
    (`analysis.benchmark_cache`); None: the environment variable PECAN_ANALYSIS_CACHE, else no cache."""
    from analysis.benchmark_cache import analyse_files

    files, results, notes = analyse_files(result_files(Path(directory)), cache_dir)
    return Benchmark(files, results, notes)


def paper_test(result: MetricResult, groups: list[str]) -> tuple[Anova, pd.DataFrame | None, str | None]:
    """The paper's test on `groups` of `result`: one-way ANOVA and Tukey HSD; (anova, tukey or None,
    why Tukey is missing). Slow (studentized range): only for what a table prints."""
    rows = result.frame(groups)
    anova = oneway_anova([np.asarray(result.values[g], dtype=float) for g in groups])
    try:
        return anova, tukey_hsd(rows, dv="value", between="method"), None
    except ValueError as exc:
        return anova, None, str(exc)


def axis_label(metric: str) -> str:
    """'trajectory_error (m²)' from the codebook."""
    unit = metric_unit(metric)
    return f"{metric} ({unit})" if unit else metric


__all__ = [
    "ALPHA", "Benchmark", "METRIC_FAMILIES", "MetricResult", "TEST_RULE", "adjust_families", "analyse_benchmark",
    "analyse_frame", "analyse_metric", "axis_label", "complete_blocks", "holm_adjust", "metric_family",
    "normalise_metric_names", "ordered", "paper_test", "read_result_file", "read_results", "result_files",
]
