"""The paper's claims judged by the benchmark analysis: one rule, the report's.

A claim (`Claim`, data from study/benchmark/claims.toml) names a metric, groups and a relation.
Its verdict comes from `analysis.benchmark`, never from a test of its own:

- a pairwise claim ("higher", "lower", "not-different") reads the report's own pairwise row of the
  result file (seed-paired Wilcoxon, Holm over the metric family): claims and report agree on every
  pair by construction;
- an omnibus claim ("effect", "no-effect") is the report's Friedman test (Holm over the family's
  metrics) on the groups the paper compared: the whole file for a sweep and for appendix D, the
  section's methods (`families`) for the main files;
- "lowest-mean" / "highest-mean" compare means only (the paper states them without a test).

Beside each verdict, the paper's own test on our data: one-way ANOVA for an omnibus claim, Tukey
HSD over the paper's groups for a pair, judged with the same relation; "DISAGREE" where the two
verdicts differ.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from analysis.benchmark import ALPHA, METRIC_FAMILIES, Benchmark, MetricResult, analyse_frame, paper_test
from analysis.benchmark_tests import oneway_anova

PAIR_RELATIONS = ("higher", "lower", "not-different")
OMNIBUS_RELATIONS = ("effect", "no-effect")
MEAN_RELATIONS = ("lowest-mean", "highest-mean")
RELATIONS = PAIR_RELATIONS + OMNIBUS_RELATIONS + MEAN_RELATIONS
FILES = ("main", "style_dims", "n_demos", "dims")  # dims: appendix D, one env file per style dimension
SWEEP_COLUMN = {"style_dims": "style_dim", "n_demos": "n_demos", "dims": "d"}
REF = re.compile(r"^(?P<method>[a-z0-9-]+)(@(?P<col>style_dim|n_demos|d)=(?P<value>[a-z0-9+\-]+))?$")


@dataclass(frozen=True)
class Claim:
    """One claim of the paper: its words, where the paper ran it, and what is tested."""

    id: str
    section: str  # "§5", "A", "B", "C", "D"
    quote: str  # the paper's sentence (short quote)
    direction: str  # the direction tested, in the paper's terms
    paper: str  # the paper's statistic ("" where it gives none)
    file: str  # FILES
    metric: str
    relation: str  # RELATIONS
    a: str
    b: tuple[str, ...]
    envs: tuple[str, ...]  # the environments the paper ran this claim on
    family: tuple[str, ...] = ()  # the paper's groups for its test (main files); () = the whole file
    beyond: bool = True  # also apply it to environments the paper did not run (a separate table)


@dataclass
class Verdict:
    claim: Claim
    env: str
    profile: str
    groups: tuple[str, ...] = ()
    ours: str = ""
    metric_used: str = ""
    test: str = ""
    p: float = math.nan
    reproduced: bool | None = None  # None: not evaluated
    why: str = ""
    paper_test: str = ""
    paper_p: float = math.nan
    paper_reproduced: bool | None = None

    @property
    def agree(self) -> bool | None:
        if self.reproduced is None or self.paper_reproduced is None:
            return None
        return self.reproduced == self.paper_reproduced


@dataclass
class EnvData:
    """One environment's analysed files under one profile: file kind -> comparison name."""

    env: str
    profile: str
    comparisons: dict[str, str]
    true_dim: int | None = None
    dims: dict[int, str] = field(default_factory=dict)  # appendix D: style dimension -> comparison


def _fmt(x: float) -> str:
    if not math.isfinite(x):
        return "nan"
    return f"{x:.3g}" if abs(x) >= 1000 or (x != 0 and abs(x) < 0.001) else f"{x:.3f}"


def fmt_p(p: float) -> str:
    if not math.isfinite(p):
        return "—"
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


class Judge:
    """Judges claims on one `Benchmark` (the report's analysis of a results folder)."""

    def __init__(self, bench: Benchmark) -> None:
        self.bench = bench
        self._subsets: dict[tuple, list[MetricResult]] = {}
        self._tukey: dict[tuple, tuple] = {}

    # ------------------------------------------------------------------ groups and results
    def result(self, comparison: str, env: str, metric: str) -> MetricResult | None:
        return self.bench.result(comparison, env, metric)

    def labels(self, ref: str, data: EnvData, kind: str, comparison: str, metric_env: str) -> list[str]:
        """The group labels `ref` names in the comparison (LookupError when absent)."""
        m = REF.match(ref)
        if m is None:
            raise LookupError(f"bad group reference {ref!r}")
        if m["col"] is None:
            return [m["method"]]
        col, value = m["col"], m["value"]
        groups = {g for r in self.bench.results if r.comparison == comparison and r.env == metric_env
                  for g in (d.method for d in r.descriptives)}
        prefix = f"{m['method']} ({col}="
        present = sorted(int(g[len(prefix):-1]) for g in groups if g.startswith(prefix) and g[len(prefix):-1].isdigit())
        if not present:
            raise LookupError(f"no {m['method']} {col} groups in {comparison}")
        if value.isdigit():
            picks = [int(value)]
        elif value.startswith("true"):
            if data.true_dim is None:
                raise LookupError("the env's true style dimension is unknown")
            picks = [data.true_dim + {"true": 0, "true-1": -1, "true+1": 1}[value]]
        elif value == "min":
            picks = [present[0]]
        elif value == "others":
            picks = present[1:]
        else:
            raise LookupError(f"bad setting {value!r} in {ref!r}")
        missing = [v for v in picks if v not in present]
        if missing or not picks:
            raise LookupError(f"{col}={missing or value} not in {comparison} ({col} values {present})")
        return [f"{m['method']} ({col}={v})" for v in picks]

    def dims_comparison(self, data: EnvData) -> tuple[str, str]:
        """Appendix D's comparison: PECAN at each style dimension, one group per env file, analysed
        with the report's rules as a comparison of its own; (comparison, env)."""
        name = f"{data.env}_dims" + ("" if data.profile == "ours" else f"_{data.profile}")
        key = ("dims", name)
        if key not in self._subsets:
            rows = []
            for d, comparison in sorted(data.dims.items()):
                for r in self.bench.results:
                    if r.comparison == comparison and "pecan" in r.values:
                        rows += [(name, data.env, f"pecan (d={d})", s, r.metric, v)
                                 for s, v in zip(r.seeds["pecan"], r.values["pecan"])]
            frame = pd.DataFrame(rows, columns=["comparison", "env", "method", "seed", "metric", "value"])
            self._subsets[key] = analyse_frame(frame) if len(frame) else []
        return name, data.env

    def subset(self, comparison: str, env: str, groups: tuple[str, ...]) -> dict[str, MetricResult]:
        """The report's tests on `groups` only (every metric of the comparison), by metric."""
        key = (comparison, env, groups)
        if key not in self._subsets:
            rows = []
            for r in self.bench.results:
                if r.comparison == comparison and r.env == env and all(g in r.values for g in groups):
                    rows += [(f"{comparison} [{', '.join(groups)}]", env, g, s, r.metric, v)
                             for g in groups for s, v in zip(r.seeds[g], r.values[g])]
            frame = pd.DataFrame(rows, columns=["comparison", "env", "method", "seed", "metric", "value"])
            self._subsets[key] = analyse_frame(frame) if len(frame) else []
        return {r.metric: r for r in self._subsets[key]}

    def _dims_results(self, name: str) -> dict[str, MetricResult]:
        return {r.metric: r for r in self._subsets.get(("dims", name), [])}

    # ------------------------------------------------------------------ verdicts
    def judge(self, claim: Claim, data: EnvData) -> Verdict:
        v = Verdict(claim, data.env, data.profile)
        if claim.file == "dims":
            if len(data.dims) < 2:
                v.why = "fewer than 2 style-dimension files"
                return v
            comparison, env = self.dims_comparison(data)
            results = self._dims_results(comparison)
        else:
            comparison = data.comparisons.get(claim.file)
            if comparison is None:
                v.why = f"no {claim.file} results file"
                return v
            env = data.env
            results = {r.metric: r for r in self.bench.results if r.comparison == comparison and r.env == env}
        metric = claim.metric
        if metric not in results and metric == "monotonicity" and "monotonicity_scaled" in results:
            metric = "monotonicity_scaled"  # an old file without the paper's definition: said in the table
        if metric not in results:
            v.why = f"no {claim.metric} rows"
            return v
        v.metric_used = metric
        result = results[metric]
        try:
            if claim.file == "dims":
                a_labels = [f"pecan (d={claim.a.split('=')[1]})"]
                b_labels = [f"pecan (d={ref.split('=')[1]})" for ref in claim.b]
            else:
                a_labels = self.labels(claim.a, data, claim.file, comparison, env)
                b_labels = [lab for ref in claim.b for lab in self.labels(ref, data, claim.file, comparison, env)]
        except LookupError as exc:
            v.why = str(exc)
            return v
        groups = (*a_labels, *b_labels)
        absent = [g for g in groups if g not in result.values]
        if absent:
            v.why = f"not run: {', '.join(absent)}"
            return v
        v.groups = groups
        desc = {d.method: d for d in result.descriptives}
        v.ours = "; ".join(f"{g} {_fmt(desc[g].mean)}" + (f" ± {_fmt(desc[g].se)}" if math.isfinite(desc[g].se) and desc[g].se > 0 else "")
                           for g in groups)
        family = tuple(g for g in claim.family if g in result.values) if claim.family else tuple(result.values)
        family = tuple(dict.fromkeys((*family, *groups)))
        rel = claim.relation
        if rel in MEAN_RELATIONS:
            lower = rel == "lowest-mean"
            v.reproduced = all((desc[a].mean < desc[b].mean) if lower else (desc[a].mean > desc[b].mean)
                               for a in a_labels for b in b_labels)
            v.test = "means only (the paper states no test)"
            return v
        if rel in OMNIBUS_RELATIONS:
            self._omnibus(v, comparison, env, metric, result, family)
            return v
        self._pairs(v, comparison, metric, result, a_labels, b_labels, family)
        return v

    def _omnibus(self, v: Verdict, comparison: str, env: str, metric: str, result: MetricResult,
                 family: tuple[str, ...]) -> None:
        whole = set(family) == set(result.values)
        r = result if whole else self.subset(comparison, env, family).get(metric)
        if r is None:
            v.why = "the paper's groups lack this metric"
            return
        f = r.friedman
        want = v.claim.relation == "effect"
        if f.ok:
            v.p = r.friedman_p_adj
            v.test = f"Friedman χ²({f.df1:g}) = {_fmt(f.statistic)}, {f.n} seeds, {r.k} groups; p Holm ({r.family})"
            v.reproduced = (v.p < ALPHA) == want
        elif "same value" in (f.message or ""):
            v.test = f"Friedman: {f.message} (no effect)"
            v.reproduced = not want
        else:
            v.why = f"Friedman not computable: {f.message}"
        a = oneway_anova([np.asarray(r.values[g], dtype=float) for g in family])
        if a.ok:
            v.paper_test = f"ANOVA F({a.df_between}, {a.df_within}) = {_fmt(a.f)}"
            v.paper_p = a.p
            v.paper_reproduced = (a.p < ALPHA) == want
        else:
            v.paper_test = f"ANOVA: {a.message}"
            v.paper_reproduced = (not want) if "no variance" in (a.message or "") else None

    def _pairs(self, v: Verdict, comparison: str, metric: str, result: MetricResult, a_labels: list[str],
               b_labels: list[str], family: tuple[str, ...]) -> None:
        rel = v.claim.relation
        key = (comparison, result.env, metric, family)
        if key not in self._tukey:
            self._tukey[key] = paper_test(result, list(family))
        _, tukey, tukey_why = self._tukey[key]
        oks, ps, paper_oks, paper_ps = [], [], [], []
        for a in a_labels:
            for b in b_labels:
                row = result.pair(a, b)
                mean_a, mean_b = float(np.mean(result.values[a])), float(np.mean(result.values[b]))
                p, note = float(row["primary_p_adj"]), str(row["note"])
                if note.startswith("not computable"):
                    v.why = f"{a}–{b}: {note}"
                    return
                oks.append(_pair_ok(rel, mean_a, mean_b, p))
                ps.append(p if math.isfinite(p) else 1.0)
                if tukey is not None:
                    t = tukey[((tukey.group1 == a) & (tukey.group2 == b)) | ((tukey.group1 == b) & (tukey.group2 == a))]
                    tp = float(t["p_adj"].iloc[0])
                    paper_oks.append(_pair_ok(rel, mean_a, mean_b, tp))
                    paper_ps.append(tp)
                elif tukey_why and "no variance" in tukey_why:  # every run equal: the means decide
                    paper_oks.append(_pair_ok(rel, mean_a, mean_b, 0.0 if mean_a != mean_b else 1.0))
                    paper_ps.append(0.0 if mean_a != mean_b else 1.0)
        n = len(oks)
        pick = min if rel == "not-different" else max
        v.p = pick(ps)
        v.reproduced = all(oks)
        fam = result.family if result.family != metric else "own"
        v.test = f"Wilcoxon by seed, Holm ({fam})" + (f"; {n} pairs, p = the {'smallest' if pick is min else 'largest'}" if n > 1 else "")
        if paper_oks:
            v.paper_p = pick(paper_ps)
            v.paper_reproduced = all(paper_oks)
            v.paper_test = f"Tukey HSD, {len(family)} groups"
        else:
            v.paper_test = f"Tukey: {tukey_why}"


def _pair_ok(rel: str, mean_a: float, mean_b: float, p: float) -> bool:
    sig = math.isfinite(p) and p < ALPHA
    if rel == "not-different":
        return not sig
    return sig and (mean_a > mean_b if rel == "higher" else mean_a < mean_b)


# ---------------------------------------------------------------------------------- markdown
def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _word(ok: bool | None, why: str = "") -> str:
    if ok is None:
        return f"not evaluated{': ' + why if why else ''}"
    return "yes" if ok else "**no**"


def count(verdicts: list[Verdict]) -> str:
    yes = sum(v.reproduced is True for v in verdicts)
    no = sum(v.reproduced is False for v in verdicts)
    ne = sum(v.reproduced is None for v in verdicts)
    return f"{yes} reproduced, {no} not" + (f", {ne} not evaluated" if ne else "")


def rule_text() -> str:
    return (f"Verdicts use the report's rule (`analysis.benchmark`): pairs by the seed-paired Wilcoxon "
            f"signed-rank test, Holm over every pair of every metric of the family (paper: "
            f"{', '.join(METRIC_FAMILIES['paper'])}) within the result file; effects by Friedman's test on "
            f"the paper's groups, Holm over the family's metrics; α = {ALPHA}. \"not-different\" / "
            "\"no-effect\" hold when the test is not significant: no difference found with these runs, "
            "not proof of equality. The paper's own test (one-way ANOVA, Tukey HSD over the paper's groups) "
            "is run on our data beside it; \"DISAGREE\" marks a claim where the two verdicts differ.")


def table(verdicts: list[Verdict], profiles: dict[str, list[Verdict]] | None = None) -> list[str]:
    """Markdown rows: one per claim; `profiles`: other profiles' verdicts (same order) as columns."""
    extra = list(profiles or {})
    head = ("| id | § | the paper | direction tested | paper's statistic | ours: mean ± SE | primary test | p | "
            "reproduced | paper's test on our data | p | agree |" + "".join(f" profile {p} |" for p in extra))
    lines = [head, "|" + "---|" * (12 + len(extra))]
    for i, v in enumerate(verdicts):
        c = v.claim
        direction = c.direction + (" *(scaled monotonicity: the file has no paper definition)*"
                                   if v.metric_used == "monotonicity_scaled" else "")
        others = "".join(f" {_cell(_word(profiles[p][i].reproduced, profiles[p][i].why))} |" for p in extra)
        if v.reproduced is None and not v.groups:
            lines.append(f"| {c.id} | {c.section} | {_cell(c.quote)} | {_cell(direction)} | {_cell(c.paper or '—')} "
                         f"| — | — | — | {_cell(_word(None, v.why))} | — | — | — |{others}")
            continue
        agree = {None: "—", True: "agree", False: "DISAGREE"}[v.agree]
        lines.append(
            f"| {c.id} | {c.section} | {_cell(c.quote)} | {_cell(direction)} | {_cell(c.paper or '—')} | "
            f"{_cell(v.ours)} | {_cell(v.test)} | {fmt_p(v.p)} | {_cell(_word(v.reproduced, v.why))} | "
            f"{_cell(v.paper_test or '—')} | {fmt_p(v.paper_p)} | {agree} |{others}")
    return lines
