"""The simulation benchmark: long-format result CSVs -> tests per comparison, env and metric.

One family per comparison: each CSV file is its own comparison (the six-method `driving.csv`
apart from each sweep file such as `driving_style_dims.csv`), never pooled. Sweep columns between
`seed` and `metric` (e.g. `style_dim`, `n_demos`, as the benchmark runner writes them) make each
(method, sweep setting) its own group, labelled 'pecan (style_dim=2)'.

Per (comparison, env, metric), with the rule `TEST_RULE`:
- Levene (Brown-Forsythe) for equal variances; the between-groups test is the classic ANOVA with
  Tukey HSD when it passes, Welch's ANOVA with Games-Howell when it fails, and Kruskal-Wallis with
  Dunn (Holm) when some group has no variance at all (Welch is then undefined);
- only the primary pairwise test is computed besides Dunn's (Tukey's and Games-Howell's p come from
  scipy's numerically integrated studentized range, which is slow); the others stay empty;
- the runs share their seeds across methods (a blocked design), so Friedman's test on the complete
  seeds and pairwise Wilcoxon signed-rank tests paired by seed (Holm over the metric's pairs) are
  reported beside it.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.benchmark_codebook import metric_unit
from analysis.group_tests import (
    GroupTest,
    complete_blocks,
    constant_groups,
    dunn_test,
    friedman_test,
    games_howell,
    kruskal_wallis,
    levene_test,
    welch_anova,
)
from analysis.paired import Descriptive, describe
from analysis.stats import Anova, holm, one_way_anova, tukey_hsd, wilcoxon_signed_rank

COLUMNS = ("env", "method", "run", "seed", "metric", "value")
CODEBOOK_FILE = "codebook.csv"  # results/codebook.csv describes the CSVs; it is not a result file
# display order (others follow alphabetically)
METHOD_ORDER = ("pecan", "pecan-paper", "pecan-measured", "ours-l", "ours-x", "segma", "jointvae-low", "jointvae-high")
METRIC_ORDER = ("task_accuracy", "trajectory_error", "inconsistency", "monotonicity", "disentanglement")
TEST_RULE = (
    "Levene (median-centred) p ≥ .05 → one-way ANOVA + Tukey HSD; p < .05 → Welch ANOVA + "
    "Games-Howell; a group without any variance → Kruskal-Wallis + Dunn (Holm). Beside it, the "
    "blocked design (every method run with the same seeds): Friedman on the complete seeds and "
    "pairwise Wilcoxon signed-rank tests paired by seed, Holm over the metric's pairs."
)
PAIRWISE_COLUMNS = [
    "comparison", "env", "metric", "group1", "group2", "mean1", "mean2", "diff", "tukey_p_adj",
    "games_howell_p_adj", "dunn_p_adj", "primary_test", "primary_p_adj", "seed_pairs",
    "wilcoxon_V", "wilcoxon_p", "wilcoxon_p_holm",
]


def _natural(text: str) -> tuple:
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", text))


def ordered(values: list[str] | set[str], preferred: tuple[str, ...]) -> list[str]:
    """`values` with the `preferred` ones (or their sweep variants 'pecan (...)') first in that
    order, then the rest sorted; sweep settings in numeric order (n_demos=8 before 16)."""

    def key(v: str) -> tuple:
        base = v.split(" (")[0]
        return (preferred.index(base) if base in preferred else len(preferred), _natural(v))

    return sorted(set(values), key=key)


@dataclass
class MetricResult:
    """One metric of one environment within one comparison (file), across its groups."""

    env: str
    metric: str
    descriptives: list[Descriptive]
    anova: Anova
    tukey: pd.DataFrame | None
    tukey_message: str | None
    comparison: str = ""
    levene: GroupTest | None = None
    welch: GroupTest | None = None
    kruskal: GroupTest | None = None
    friedman: GroupTest | None = None
    primary: str = "anova"  # anova, welch or kruskal
    pairwise: pd.DataFrame | None = None  # PAIRWISE_COLUMNS
    values: dict[str, list[float]] = field(default_factory=dict)

    @property
    def k(self) -> int:
        """Number of groups compared."""
        return len(self.descriptives)

    @property
    def omnibus(self) -> GroupTest | Anova:
        """The primary between-groups test."""
        return {"welch": self.welch, "kruskal": self.kruskal}.get(self.primary) or self.anova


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


def _sweep_labels(df: pd.DataFrame, sweep: list[str]) -> pd.Series:
    """' (style_dim=2, n_demos=16)' per row from the sweep columns (integers shown without .0)."""

    def show(v: object) -> str:
        return str(int(v)) if isinstance(v, float) and v.is_integer() else str(v)

    return df[sweep].apply(
        lambda r: " (" + ", ".join(f"{c}={show(r[c])}" for c in sweep if pd.notna(r[c])) + ")",
        axis=1,
    ).str.replace(" ()", "", regex=False)


def read_results(directory: Path) -> tuple[pd.DataFrame, list[str], list[str]]:
    """Concatenate the valid long-format CSVs of `directory`; (data, files used, notes).

    The data carry a `comparison` column: the file's stem (one family per file).
    """
    if not directory.is_dir():
        raise ValueError(f"benchmark directory {directory} does not exist")
    frames, used, notes = [], [], []
    for path in sorted(directory.glob("*.csv")):
        if path.name == CODEBOOK_FILE:
            continue
        try:
            df = pd.read_csv(path)
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
            notes.append(f"{path.name}: not a readable CSV ({str(exc).splitlines()[0]}); skipped")
            continue
        missing = [c for c in COLUMNS if c not in df.columns]
        if missing:
            notes.append(f"{path.name}: missing column(s) {', '.join(missing)}; skipped")
            continue
        sweep = [c for c in df.columns if c not in COLUMNS]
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
        df["comparison"] = path.stem
        key = ["env", "method", "run", "metric"]
        dupes = int(df.duplicated(key, keep="last").sum())
        if dupes:
            notes.append(f"{path.name}: {dupes} duplicate (env, method, run, metric) row(s): "
                         "the last one read kept")
            df = df.drop_duplicates(key, keep="last")
        frames.append(df)
        used.append(path.name)
    if not frames:
        return pd.DataFrame(columns=[*COLUMNS, "comparison"]), used, notes
    return pd.concat(frames, ignore_index=True), used, notes


def _seed_pairs(rows: pd.DataFrame, a: str, b: str) -> tuple[int, float, float]:
    wide = rows[rows["method"].isin([a, b])].pivot_table(
        index="seed", columns="method", values="value", aggfunc="first").dropna()
    if a not in wide or b not in wide:
        return 0, np.nan, np.nan
    w = wilcoxon_signed_rank(wide[b].to_numpy(), wide[a].to_numpy())
    return len(wide), (w.statistic if w.ok else np.nan), (w.p if w.ok else np.nan)


def _pairwise(comparison: str, env: str, metric: str, rows: pd.DataFrame, methods: list[str],
              tukey: pd.DataFrame | None, primary: str) -> pd.DataFrame:
    means = rows.groupby("method")["value"].mean()
    lookup = {"gh": {}}
    if primary == "welch":  # scipy's studentized range integrates numerically: only when used
        gh = games_howell(rows, dv="value", between="method")
        lookup["gh"] = {(r.group1, r.group2): r.p_adj for r in gh.itertuples()}
    try:
        dunn = dunn_test(rows, dv="value", between="method")
        lookup["dunn"] = {(r.group1, r.group2): r.p_adj for r in dunn.itertuples()}
    except ValueError:
        lookup["dunn"] = {}
    lookup["tukey"] = ({(r.group1, r.group2): r.p_adj for r in tukey.itertuples()}
                       if tukey is not None else {})
    out = []
    for a, b in itertools.combinations(methods, 2):
        key = (a, b) if a < b else (b, a)
        n_seeds, v, p = _seed_pairs(rows, a, b)
        primary_p = lookup[{"anova": "tukey", "welch": "gh", "kruskal": "dunn"}[primary]].get(key, np.nan)
        out.append({
            "comparison": comparison, "env": env, "metric": metric, "group1": a, "group2": b,
            "mean1": float(means[a]), "mean2": float(means[b]), "diff": float(means[b] - means[a]),
            "tukey_p_adj": lookup["tukey"].get(key, np.nan), "games_howell_p_adj":
            lookup["gh"].get(key, np.nan), "dunn_p_adj": lookup["dunn"].get(key, np.nan),
            "primary_test": {"anova": "Tukey HSD", "welch": "Games-Howell", "kruskal": "Dunn (Holm)"}[
                primary], "primary_p_adj": primary_p, "seed_pairs": n_seeds, "wilcoxon_V": v,
            "wilcoxon_p": p,
        })
    table = pd.DataFrame(out, columns=[c for c in PAIRWISE_COLUMNS if c != "wilcoxon_p_holm"])
    table["wilcoxon_p_holm"] = holm(table["wilcoxon_p"].to_numpy(dtype=float)) if len(table) else []
    return table[PAIRWISE_COLUMNS]


def analyse_metric(comparison: str, env: str, metric: str, rows: pd.DataFrame) -> MetricResult:
    """Every test of one metric of one comparison (`rows`: method, seed, value)."""
    methods = ordered(set(rows["method"]), METHOD_ORDER)
    desc = [describe(rows.loc[rows["method"] == m, "value"], m) for m in methods]
    anova = one_way_anova(rows, dv="value", between="method")
    levene = levene_test(rows, dv="value", between="method")
    welch = welch_anova(rows, dv="value", between="method")
    kruskal = kruskal_wallis(rows, dv="value", between="method")
    friedman = friedman_test(rows, block="seed", dv="value", between="method")
    groups = {m: rows.loc[rows["method"] == m, "value"].to_numpy(float) for m in methods}
    if constant_groups(groups):
        primary = "kruskal"
    elif levene.ok and levene.p < 0.05:
        primary = "welch"
    else:
        primary = "anova"
    tukey, message = None, "Tukey HSD not computed: not the primary test (see TEST_RULE)"
    if primary == "anova":
        try:
            tukey, message = tukey_hsd(rows, dv="value", between="method"), None
        except ValueError as exc:
            tukey, message = None, str(exc)
    pairwise = _pairwise(comparison, env, metric, rows, methods, tukey, primary) if len(methods) > 1 else None
    return MetricResult(
        env, metric, desc, anova, tukey, message, comparison, levene, welch, kruskal, friedman,
        primary, pairwise, {m: groups[m].tolist() for m in methods},
    )


def analyse_benchmark(directory: Path) -> Benchmark:
    """The tests of every (comparison, env, metric) in the CSVs of `directory` (one family per file)."""
    data, files, notes = read_results(Path(directory))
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
    return Benchmark(files, results, notes)


def axis_label(metric: str) -> str:
    """'trajectory_error (m²)' from the codebook."""
    unit = metric_unit(metric)
    return f"{metric} ({unit})" if unit else metric


__all__ = [
    "Benchmark", "MetricResult", "analyse_benchmark", "analyse_metric", "axis_label", "ordered",
    "read_results", "complete_blocks", "TEST_RULE",
]
