"""The held-out table of docs/heldout.md: every held-out set × every method, beside the floors,
with issue 32 item 2's goals marked.

A set is an environment trained on the held-out seeds 100, 101, … (`HELDOUT_SEED` + run). Its
rows are ordinary benchmark files: `<dir>/<set>.csv` for the profile `ours` methods and
`<dir>/paper/<set>.csv` for the paper preset (`PecanConfig.paper`, method `paper:pecan` here),
each with its sidecar, resumed run by run as `pecan-study benchmark` resumes. Reading them needs
no training, so the table prints in seconds once the files exist.

Floors: `ref: random latent` (`study.benchmark.references`), the mean of `FLOOR_DRAWS` draws
(seeds 100, 101, …). Goals (for `pecan`, the library defaults): task accuracy ≥ 0.95,
monotonicity (paper's definition) ≥ 0.70, decoded agreement ≥ 0.90, decoded monotonicity ≥ 0.90,
and better than `paper:pecan` on the same seeds: every one of those metrics and inconsistency at
least as good (inconsistency: at most), at least one strictly better.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd

from study.benchmark.defaults import DEFAULT_COMPARISON

HELDOUT_SEED = 100
HELDOUT_RUNS = 20
FLOOR_DRAWS = 5
PAPER_PREFIX = "paper:"
DEFAULT_DIR = Path("results") / "heldout"
# the default comparison of `pecan-study benchmark` (profile ours) and the paper preset
OURS_METHODS = DEFAULT_COMPARISON["ours"]
DEFAULT_METHODS = OURS_METHODS + (PAPER_PREFIX + "pecan",)
DEFAULT_METHOD = "pecan"  # the row the goals are for
PRESET = PAPER_PREFIX + "pecan"  # the row it must beat


@dataclass(frozen=True)
class HeldoutSet:
    """A held-out set: the env it trains on and its status in docs/heldout.md."""

    name: str
    env: str
    status: str  # "seen" (its seeds were read by earlier decisions), "held out", "held-out family"


SETS: dict[str, HeldoutSet] = {s.name: s for s in (
    HeldoutSet("driving", "driving", "seen"),
    HeldoutSet("robot-arm", "robot-arm", "seen"),
    HeldoutSet("polynomial-4", "polynomial-4", "held out"),
    HeldoutSet("polynomial-5", "polynomial-5", "held out"),
    HeldoutSet("polynomial-6", "polynomial-6", "held out"),
    HeldoutSet("platforms", "platforms", "held-out family"),
    HeldoutSet("reach-3", "reach-3", "held-out family"),
    HeldoutSet("reach-2", "reach-2", "held-out family"),
)}


@dataclass(frozen=True)
class Goal:
    metric: str
    label: str
    higher_is_better: bool
    threshold: float | None  # None: compared with the preset only


GOALS = (
    Goal("task_accuracy", "task acc.", True, 0.95),
    Goal("monotonicity", "monotonicity", True, 0.70),
    Goal("inconsistency", "inconsistency", False, None),
    Goal("decoded_agreement", "dec. agreement", True, 0.90),
    Goal("decoded_monotonicity", "dec. monotonicity", True, 0.90),
)
TABLE_METRICS = tuple(g.metric for g in GOALS)


def parse_sets(text: str | None) -> tuple[str, ...]:
    """`--sets a,b` -> set names (None: every set); ValueError naming the valid ones."""
    if text is None:
        return tuple(SETS)
    names = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [n for n in names if n not in SETS]
    if bad or not names:
        raise ValueError(f"unknown held-out set(s) {', '.join(bad) or repr(text)}; valid sets: {', '.join(SETS)}")
    return names


def split_methods(methods: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    """Method names ('paper:NAME' = NAME under profile paper) -> profile -> names, validated."""
    from pecan.methods import get_method

    out: dict[str, list[str]] = {"ours": [], "paper": []}
    for m in methods:
        profile, name = ("paper", m[len(PAPER_PREFIX):]) if m.startswith(PAPER_PREFIX) else ("ours", m)
        get_method(name, profile)  # ValueError listing the valid names
        out[profile].append(name)
    if not methods:
        raise ValueError("no methods given")
    return {p: tuple(v) for p, v in out.items() if v}


def set_file(directory: Path, name: str, profile: str, preset_dir: Path | None = None) -> Path:
    """<dir>/<set>.csv (profile ours) or <dir>/paper/<set>.csv, '-' written '_' as results/ does;
    with `preset_dir`, the paper profile's file is <preset_dir>/<set>.csv instead (a new default's
    rows in their own folder, read beside the preset's existing files)."""
    stem = name.replace("-", "_") + ".csv"
    if profile == "ours":
        return Path(directory) / stem
    return Path(preset_dir) / stem if preset_dir is not None else Path(directory) / profile / stem


def _held_runs(out: Path, cfg: Any) -> int | None:
    """The runs of an existing held-out file whose sidecar differs from `cfg` only in `runs`
    (None: no such file; the runner then checks or starts it as usual)."""
    from study.benchmark import store

    side = store.read_sidecar(out) if out.exists() else None
    if not side or "config" not in side:
        return None
    old, new = dict(side["config"]), cfg.to_dict()
    same = {k: v for k, v in old.items() if k != "runs"} == {k: v for k, v in new.items() if k != "runs"}
    return int(old["runs"]) if same and old.get("runs") is not None else None


def _grow(out: Path, runs: int) -> None:
    """Record `runs` in the sidecar of a held-out file that is to grow to it (rows are kept)."""
    from study.benchmark import store

    side = store.read_sidecar(out) or {}
    side["config"]["runs"] = runs
    store.write_sidecar(out, side)


def run_heldout(sets: tuple[str, ...], methods: tuple[str, ...], runs: int, directory: Path = DEFAULT_DIR,
                jobs: int = 1, max_steps: int | None = None, force: bool = False,
                on_result: Callable[[str, Any, int, int], None] | None = None,
                envs: dict[str, Any] | None = None, preset_dir: Path | None = None) -> list[Any]:
    """Train (or resume) every set × profile file; the failed `JobResult`s. A file may grow in
    runs; one that holds more runs than `runs` is left as it is (the table reads its first
    `runs`; a missing one among them is retried by asking for the file's own number of runs).
    `preset_dir`: where the paper preset's files live (`set_file`)."""
    from study.benchmark.envs import available_envs
    from study.benchmark.runner import BenchmarkConfig, run_benchmark

    envs = available_envs() if envs is None else envs
    failures = []
    for name in sets:
        hs = SETS[name]
        if hs.env not in envs:
            raise ValueError(f"held-out set {name}: env {hs.env!r} is not available here ({', '.join(envs)})")
        for profile, names in split_methods(methods).items():
            cfg = BenchmarkConfig(hs.env, names, runs, HELDOUT_SEED, max_steps=max_steps, profile=profile)
            out = set_file(directory, name, profile, preset_dir)
            held = None if force else _held_runs(out, cfg)
            if held is not None and held > runs:
                continue
            if held is not None and held < runs:
                _grow(out, runs)
            callback = None if on_result is None else (lambda r, d, t, n=name: on_result(n, r, d, t))
            outcome = run_benchmark(cfg, envs[hs.env], out, jobs=jobs, force=force, on_result=callback)
            failures += outcome.failures
    return failures


def _read(out: Path, runs: int, prefix: str) -> pd.DataFrame:
    from study.benchmark import store

    if not out.exists():
        return pd.DataFrame(columns=["method", "run", "metric", "value"])
    df = pd.DataFrame(store.read_rows(out))
    df = df[(df["run"].astype(int) < runs) & df["metric"].isin(TABLE_METRICS)].copy()
    df["value"] = df["value"].astype(float)
    df["method"] = prefix + df["method"]
    return df[["method", "run", "metric", "value"]]


def floors(provider: Any, draws: int = FLOOR_DRAWS) -> dict[str, float]:
    """metric -> the random-latent floor, mean of `draws` draws (seeds HELDOUT_SEED + i)."""
    from study.benchmark.references import REFERENCES, reference_metrics

    data = provider.load()
    rows = [reference_metrics(REFERENCES[0], data, provider, HELDOUT_SEED + i) for i in range(draws)]
    return {m: float(np.mean([r[m] for r in rows])) for m in TABLE_METRICS}


def _better(goal: Goal, a: float, b: float) -> bool:
    return a > b if goal.higher_is_better else a < b


def goal_marks(means: dict[str, float], preset: dict[str, float] | None) -> list[str]:
    """Labels of the goals `means` misses ([] = every goal met): a threshold not reached (a
    decoded metric without a value does not apply: the env has no measure), and 'paper preset'
    when it does not beat `preset` (module docstring; 'no paper preset' without its rows)."""
    missed = []
    for g in GOALS:
        value = means.get(g.metric, math.nan)
        if g.threshold is None or (not math.isfinite(value) and g.metric.startswith("decoded_")):
            continue
        if not (math.isfinite(value) and (value >= g.threshold if g.higher_is_better else value <= g.threshold)):
            missed.append(g.label)
    if not preset:
        return missed + ["no paper preset"]
    pairs = [(g, means.get(g.metric, math.nan), preset.get(g.metric, math.nan)) for g in GOALS]
    pairs = [(g, a, b) for g, a, b in pairs if math.isfinite(a) and math.isfinite(b)]
    if any(_better(g, b, a) for g, a, b in pairs) or not any(_better(g, a, b) for g, a, b in pairs):
        missed.append("paper preset")
    return missed


def heldout_frame(sets: tuple[str, ...], runs: int, directory: Path = DEFAULT_DIR,
                  methods: tuple[str, ...] = DEFAULT_METHODS, envs: dict[str, Any] | None = None,
                  floor_draws: int = FLOOR_DRAWS, preset_dir: Path | None = None) -> pd.DataFrame:
    """One row per set × method (+ a `ref: random latent` row per set): set, status, method, n
    runs, each metric's mean and `<metric>_floor`, `<metric>_ok` (threshold met; None without a
    threshold or value) and `goals` ('met' / 'missed: …' for `pecan`, '' for the others).
    `preset_dir`: where the paper preset's files live (`set_file`)."""
    from study.benchmark.envs import available_envs

    envs = available_envs() if envs is None else envs
    rows: list[dict[str, Any]] = []
    for name in sets:
        hs = SETS[name]
        parts = [_read(set_file(directory, name, p, preset_dir), runs, "" if p == "ours" else p + ":")
                 for p in ("ours", "paper")]
        df = pd.concat([p for p in parts if not p.empty]) if any(not p.empty for p in parts) else parts[0]
        floor = floors(envs[hs.env], floor_draws) if hs.env in envs else {}
        means = {m: df[df["method"] == m].groupby("metric")["value"].mean().to_dict() for m in methods}
        for method in methods:
            sub = df[df["method"] == method]
            row: dict[str, Any] = {"set": name, "status": hs.status, "method": method,
                                   "n": int(sub["run"].nunique()) if not sub.empty else 0}
            for g in GOALS:
                value = float(means[method].get(g.metric, math.nan))
                row[g.metric] = value
                row[g.metric + "_floor"] = floor.get(g.metric, math.nan)
                row[g.metric + "_ok"] = (None if g.threshold is None or not math.isfinite(value)
                                         else bool(value >= g.threshold if g.higher_is_better else value <= g.threshold))
            if method == DEFAULT_METHOD:
                if row["n"] == 0:
                    row["goals"] = "not run"
                else:
                    missed = goal_marks(means[method], means.get(PRESET))
                    row["goals"] = "met" if not missed else "missed: " + ", ".join(missed)
            else:
                row["goals"] = "" if row["n"] else "not run"
            rows.append(row)
    return pd.DataFrame(rows)


def _cell(row: pd.Series, metric: str) -> str:
    value, floor, ok = row[metric], row[metric + "_floor"], row[metric + "_ok"]
    if not math.isfinite(value):
        return "—"
    mark = "" if ok is None or (isinstance(ok, float) and math.isnan(ok)) else (" ✓" if ok else " ✗")
    return f"{value:.3f}{mark} ({floor:.3f})" if math.isfinite(floor) else f"{value:.3f}{mark}"


HEADERS = ["set", "method", "n"] + [
    f"{g.label}{f' ≥ {g.threshold:g}' if g.threshold is not None else ''} (floor)" for g in GOALS] + ["goals"]


def table_cells(frame: pd.DataFrame) -> list[list[str]]:
    """The printed table's rows (HEADERS' columns): each metric 'mean ✓/✗ (floor)'."""
    return [[f"{r['set']} ({r['status']})", r["method"], str(r["n"])] + [_cell(r, m) for m in TABLE_METRICS]
            + [r["goals"]] for _, r in frame.iterrows()]


def markdown(frame: pd.DataFrame) -> str:
    """The table as markdown (docs/heldout.md's Results)."""
    lines = ["| " + " | ".join(HEADERS) + " |", "|" + "---|" * len(HEADERS)]
    lines += ["| " + " | ".join(c.replace("|", "/") for c in cells) + " |" for cells in table_cells(frame)]
    return "\n".join(lines)


def rich_table(frame: pd.DataFrame, title: str) -> Any:
    from rich.table import Table

    table = Table(title=title)
    for h in HEADERS:
        table.add_column(h, justify="left" if h in ("set", "method", "goals") else "right")
    for cells in table_cells(frame):
        table.add_row(*cells)
    return table


def title(sets: tuple[str, ...], runs: int) -> str:
    """A one-line description of what the table holds."""
    return (f"held-out sets {', '.join(sets)}: seeds {HELDOUT_SEED}–{HELDOUT_SEED + runs - 1}; "
            f"mean over runs (random-latent floor, {FLOOR_DRAWS} draws); goals for {DEFAULT_METHOD} vs {PRESET}")
