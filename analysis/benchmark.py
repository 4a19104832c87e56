"""The simulation benchmark: long-format result CSVs -> ANOVA and Tukey HSD per env and metric.

Files may carry sweep columns between `seed` and `metric` (e.g. `style_dim`, `n_demos`, as the
benchmark runner writes them); each (method, sweep setting) is then its own group, labelled
'pecan (style_dim=2)', as in `study.benchmark.summary`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from analysis.paired import Descriptive, describe
from analysis.stats import Anova, one_way_anova, tukey_hsd

COLUMNS = ("env", "method", "run", "seed", "metric", "value")
# display order (others follow alphabetically)
METHOD_ORDER = ("pecan", "ours-l", "ours-x", "segma", "jointvae-low", "jointvae-high")
METRIC_ORDER = ("task_accuracy", "trajectory_error", "inconsistency", "monotonicity", "disentanglement")


def ordered(values: list[str] | set[str], preferred: tuple[str, ...]) -> list[str]:
    """`values` with the `preferred` ones (or their sweep variants 'pecan (...)') first in that
    order, then the rest sorted."""

    def key(v: str) -> tuple[int, str]:
        base = v.split(" (")[0]
        return (preferred.index(base) if base in preferred else len(preferred), v)

    return sorted(set(values), key=key)


@dataclass
class MetricResult:
    """One metric of one environment across methods."""

    env: str
    metric: str
    descriptives: list[Descriptive]
    anova: Anova
    tukey: pd.DataFrame | None
    tukey_message: str | None


@dataclass
class Benchmark:
    """Every metric result, the files read, and notes about rows or files left out."""

    files: list[str]
    results: list[MetricResult]
    notes: list[str] = field(default_factory=list)


def _sweep_labels(df: pd.DataFrame, sweep: list[str]) -> pd.Series:
    """' (style_dim=2, n_demos=16)' per row from the sweep columns (integers shown without .0)."""

    def show(v: object) -> str:
        return str(int(v)) if isinstance(v, float) and v.is_integer() else str(v)

    return df[sweep].apply(
        lambda r: " (" + ", ".join(f"{c}={show(r[c])}" for c in sweep if pd.notna(r[c])) + ")",
        axis=1,
    ).str.replace(" ()", "", regex=False)


def read_results(directory: Path) -> tuple[pd.DataFrame, list[str], list[str]]:
    """Concatenate the valid long-format CSVs of `directory`; (data, files used, notes)."""
    if not directory.is_dir():
        raise ValueError(f"benchmark directory {directory} does not exist")
    frames, used, notes = [], [], []
    for path in sorted(directory.glob("*.csv")):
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
        frames.append(df)
        used.append(path.name)
    if not frames:
        return pd.DataFrame(columns=list(COLUMNS)), used, notes
    data = pd.concat(frames, ignore_index=True)
    key = ["env", "method", "run", "metric"]
    dupes = int(data.duplicated(key, keep="last").sum())
    if dupes:
        notes.append(f"{dupes} duplicate (env, method, run, metric) row(s): the last one read kept")
        data = data.drop_duplicates(key, keep="last")
    return data.reset_index(drop=True), used, notes


def analyse_benchmark(directory: Path) -> Benchmark:
    """ANOVA across methods and Tukey HSD for every (env, metric) in the CSVs of `directory`."""
    data, files, notes = read_results(Path(directory))
    results = []
    for env in sorted(data["env"].unique()):
        env_data = data[data["env"] == env]
        for metric in ordered(set(env_data["metric"]), METRIC_ORDER):
            rows = env_data[env_data["metric"] == metric]
            methods = ordered(set(rows["method"]), METHOD_ORDER)
            desc = [describe(rows.loc[rows["method"] == m, "value"], m) for m in methods]
            anova = one_way_anova(rows, dv="value", between="method")
            try:
                tukey, message = tukey_hsd(rows, dv="value", between="method"), None
            except ValueError as exc:
                tukey, message = None, str(exc)
            results.append(MetricResult(env, metric, desc, anova, tukey, message))
    return Benchmark(files, results, notes)
