"""Summaries of a benchmark CSV: mean ± SE per method and metric, one-way ANOVA, Tukey HSD, and the
paper's directions (SPEC §3) checked one by one.

    python -m study.benchmark.summary results/driving.csv --command "pecan-study benchmark ..."

prints the Markdown of `results/README.md`. Statistics come from `analysis.stats` (classic one-way
ANOVA, Tukey HSD with statsmodels; diff = mean(group2) - mean(group1)).
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from study.benchmark.evaluate import METRICS

ALPHA = 0.05


def load_results(path: str | Path) -> pd.DataFrame:
    """The long-format results CSV as a DataFrame (value as float), in today's vocabulary: a
    `profile` column ("ours" for files written before it) and the paper's monotonicity as
    `monotonicity`, ours as `monotonicity_scaled`, however old the file (`store.upgrade_frame`)."""
    from study.benchmark.store import upgrade_frame

    df = pd.read_csv(path)
    missing = {"env", "method", "run", "seed", "metric", "value"} - set(df.columns)
    if missing:
        raise ValueError(f"{path} is not a benchmark results file (missing columns {sorted(missing)})")
    df = upgrade_frame(df)
    df["value"] = df["value"].astype(float)
    sweep = [c for c in ("style_dim", "n_demos") if c in df.columns]
    if sweep:  # a sweep: each (method, setting) is its own group
        df["method"] = df["method"] + df[sweep].apply(
            lambda r: " (" + ", ".join(f"{c}={int(r[c])}" for c in sweep) + ")", axis=1
        )
    return df


def method_order(df: pd.DataFrame) -> list[str]:
    """Methods in registry order (pecan, ours-l, ...), sweep settings after their method, others last."""
    from pecan.methods import METHODS

    names = list(METHODS)

    def rank(label: str) -> tuple[int, str]:
        base = label.split(" (")[0]
        return (names.index(base) if base in names else len(names), label)

    return sorted(dict.fromkeys(df["method"]), key=rank)


def mean_se(df: pd.DataFrame) -> pd.DataFrame:
    """Rows (method, metric) with mean, SE (sd / sqrt(n), ddof 1) and n."""
    g = df.groupby(["method", "metric"], sort=False)["value"]
    out = g.agg(["mean", "std", "count"]).reset_index()
    out["se"] = out["std"] / out["count"].pow(0.5)
    return out.rename(columns={"count": "n"})[["method", "metric", "mean", "se", "n"]]


def fmt_value(x: float) -> str:
    if not math.isfinite(x):
        return "nan"
    return f"{x:.3g}" if abs(x) >= 1000 or (x != 0 and abs(x) < 0.001) else f"{x:.3f}"


def summary_markdown(df: pd.DataFrame, metrics: tuple[str, ...] = METRICS,
                     references: pd.DataFrame | None = None) -> str:
    """Markdown table: one row per method, one column per metric, 'mean ± SE'; the reference rows
    (`study.benchmark.references`: floors and ceiling) below the methods, in italics."""
    stats = mean_se(df).set_index(["method", "metric"])
    metrics = tuple(m for m in metrics if m in set(df["metric"]))
    lines = ["| method | n | " + " | ".join(metrics) + " |", "|---|---|" + "---|" * len(metrics)]

    def cell(table: pd.DataFrame, method: str, metric: str) -> str:
        if (method, metric) not in table.index:
            return "—"
        mean, se = table.loc[(method, metric), "mean"], table.loc[(method, metric), "se"]
        return fmt_value(mean) if not math.isfinite(se) or se == 0 else f"{fmt_value(mean)} ± {fmt_value(se)}"

    for method in method_order(df):
        n = int(stats.loc[[k for k in stats.index if k[0] == method][0], "n"])
        lines.append(f"| {method} | {n} | " + " | ".join(cell(stats, method, m) for m in metrics) + " |")
    if references is not None and not references.empty:
        ref = mean_se(references).set_index(["method", "metric"])
        for method in dict.fromkeys(references["method"]):
            n = int(references[references["method"] == method]["run"].nunique())
            lines.append(f"| *{method}* | {n} | " + " | ".join(cell(ref, method, m) for m in metrics) + " |")
    return "\n".join(lines)


def anova_markdown(df: pd.DataFrame) -> str:
    """One line per metric: F(df1, df2), p and eta²."""
    from analysis.stats import one_way_anova

    lines = ["| metric | F | p | η² |", "|---|---|---|---|"]
    for metric in [m for m in METRICS if m in set(df["metric"])]:
        a = one_way_anova(df[df["metric"] == metric], dv="value", between="method")
        f = f"F({a.df_between}, {a.df_within}) = {fmt_value(a.f)}" if a.ok else a.message
        lines.append(f"| {metric} | {f} | {fmt_p(a.p)} | {fmt_value(a.eta_sq)} |")
    return "\n".join(lines)


def fmt_p(p: float) -> str:
    if not math.isfinite(p):
        return "nan"
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def tukey(df: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Tukey HSD table of one metric (analysis.stats conventions)."""
    from analysis.stats import tukey_hsd

    return tukey_hsd(df[df["metric"] == metric], dv="value", between="method")


def pair_p(table: pd.DataFrame, a: str, b: str) -> float:
    """Adjusted p of the pair (a, b) in a Tukey table."""
    row = table[((table.group1 == a) & (table.group2 == b)) | ((table.group1 == b) & (table.group2 == a))]
    if row.empty:
        raise ValueError(f"no Tukey pair {a} vs {b}")
    return float(row["p_adj"].iloc[0])


@dataclass(frozen=True)
class Direction:
    """One of the paper's findings: `metric` of `a` vs `b`; relation '>', '<' (significant) or '='."""

    metric: str
    a: str
    relation: str
    b: str

    def text(self) -> str:
        words = {">": "higher than", "<": "lower than", "=": "not significantly different from"}
        return f"{self.metric}: {self.a} {words[self.relation]} {self.b}"


PAPER_DIRECTIONS = (
    Direction("task_accuracy", "pecan", "=", "segma"),
    Direction("task_accuracy", "pecan", ">", "ours-l"),
    Direction("inconsistency", "pecan", "<", "ours-l"),
    Direction("inconsistency", "pecan", "<", "segma"),
    Direction("monotonicity", "pecan", ">", "ours-x"),
    Direction("monotonicity", "pecan", ">", "segma"),
    Direction("task_accuracy", "pecan", ">", "jointvae-low"),
    Direction("task_accuracy", "pecan", ">", "jointvae-high"),
    Direction("monotonicity", "pecan", ">", "jointvae-low"),
    Direction("monotonicity", "pecan", ">", "jointvae-high"),
    # not in the paper: the consistency claims again with the scale-free inconsistency
    Direction("inconsistency_rel", "pecan", "<", "ours-l"),
    Direction("inconsistency_rel", "pecan", "<", "segma"),
)


def check_directions(df: pd.DataFrame) -> list[dict]:
    """For each paper direction whose methods are present: the means, Tukey p_adj and a verdict."""
    means = df.groupby(["method", "metric"])["value"].mean()
    present = set(df["method"])
    tables: dict[str, pd.DataFrame] = {}
    out = []
    for d in PAPER_DIRECTIONS:
        if not {d.a, d.b} <= present or d.metric not in set(df["metric"]):
            continue
        ma, mb = float(means[(d.a, d.metric)]), float(means[(d.b, d.metric)])
        try:
            if d.metric not in tables:
                tables[d.metric] = tukey(df, d.metric)
            p = pair_p(tables[d.metric], d.a, d.b)
        except ValueError:  # no variance within any group (e.g. every run at accuracy 1.0)
            p = 0.0 if ma != mb else 1.0
        if d.relation == "=":
            ok = p >= ALPHA
        else:
            ok = p < ALPHA and (ma > mb if d.relation == ">" else ma < mb)
        out.append({"direction": d.text(), "mean_a": ma, "mean_b": mb, "p_adj": p, "reproduced": ok})
    return out


def directions_markdown(df: pd.DataFrame) -> str:
    lines = ["| paper's finding | means (a vs b) | Tukey p_adj | reproduced |", "|---|---|---|---|"]
    for c in check_directions(df):
        lines.append(
            f"| {c['direction']} | {fmt_value(c['mean_a'])} vs {fmt_value(c['mean_b'])} | {fmt_p(c['p_adj'])} | "
            f"{'yes' if c['reproduced'] else '**no**'} |"
        )
    return "\n".join(lines)


def tukey_markdown(df: pd.DataFrame) -> str:
    """Every significant Tukey pair per metric, as 'a > b (p_adj)' with the larger mean first."""
    lines = []
    for metric in [m for m in METRICS if m in set(df["metric"])]:
        try:
            t = tukey(df, metric)
        except ValueError as exc:
            lines.append(f"- **{metric}**: {exc}")
            continue
        sig = t[t.p_adj < ALPHA]
        pairs = [  # larger mean first
            f"{r.group2} > {r.group1} ({fmt_p(r.p_adj)})" if r.diff > 0 else f"{r.group1} > {r.group2} ({fmt_p(r.p_adj)})"
            for r in sig.itertuples()
        ]
        lines.append(f"- **{metric}**: " + ("; ".join(pairs) if pairs else "no significant pair"))
    return "\n".join(lines)


def timing_markdown(sidecar: dict) -> str:
    """Median training / evaluation seconds per method and the wall time of each call, from the sidecar."""
    t = pd.DataFrame(sidecar.get("timings", []))
    if t.empty:
        return "No timings recorded."
    med = t.groupby("method", sort=False)[["train_seconds", "eval_seconds"]].median()
    lines = ["| method | median train s | median eval s |", "|---|---|---|"]
    for method in [m for m in method_order(t) if m in med.index]:
        lines.append(f"| {method} | {med.loc[method, 'train_seconds']:.2f} | {med.loc[method, 'eval_seconds']:.2f} |")
    for call in sidecar.get("wall_seconds_per_call", []):
        lines.append("")
        lines.append(f"Wall time: {call['n_trained']} models with --jobs {call['jobs']} in {call['seconds'] / 60:.1f} min.")
    return "\n".join(lines)


def report_markdown(df: pd.DataFrame, command: str | None = None, references: pd.DataFrame | None = None) -> str:
    """The whole summary: the encoder and the decoded tables with their reference rows, ANOVA,
    Tukey pairs and the paper's directions."""
    from study.benchmark.evaluate import DECODED_METRICS, ENCODER_METRICS

    parts = []
    if command:
        parts += ["Command:", "", "```bash", command, "```", ""]
    n_runs = df.groupby("method")["run"].nunique().min()
    parts += [f"Mean ± SE over {n_runs} runs per method (env {', '.join(sorted(set(df['env'])))}).", ""]
    parts += ["Encoder metrics (SPEC §3, on the full trajectory set); reference rows in italics:", ""]
    parts += [summary_markdown(df, ENCODER_METRICS, references), ""]
    if set(DECODED_METRICS) & set(df["metric"]):
        parts += ["Decoded metrics (what a participant meets: the 9 × 9 interface grid decoded in every "
                  "task and measured; agreement within the study's tolerance):", ""]
        parts += [summary_markdown(df, DECODED_METRICS, references), ""]
    parts += ["One-way ANOVA per metric:", "", anova_markdown(df), ""]
    parts += ["Significant Tukey HSD pairs (adjusted p < 0.05):", "", tukey_markdown(df), ""]
    if check_directions(df):  # sweeps label methods "pecan (style_dim=3)": no paper pairs there
        parts += ["The paper's directions:", "", directions_markdown(df), ""]
    return "\n".join(parts)


def references_for(df: pd.DataFrame) -> pd.DataFrame | None:
    """The reference rows for the env of a results frame (None for an env with no provider)."""
    from study.benchmark.envs import available_envs
    from study.benchmark.references import reference_rows

    envs = sorted(set(df["env"]))
    if len(envs) != 1 or envs[0] not in available_envs():
        return None
    return reference_rows(available_envs()[envs[0]], int(df["run"].nunique()), int(df["seed"].min()))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("csv")
    parser.add_argument("--command", default=None, help="the command that produced the CSV")
    parser.add_argument("--no-references", action="store_true", help="leave out the floor/ceiling rows")
    args = parser.parse_args(argv)
    df = load_results(args.csv)
    print(report_markdown(df, args.command, None if args.no_references else references_for(df)))
    side = Path(args.csv).with_suffix(".json")
    if side.exists():
        print("Timings (one torch thread per worker):", "", timing_markdown(json.loads(side.read_text())), "", sep="\n")


if __name__ == "__main__":
    main()
