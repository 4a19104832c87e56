"""Held-out check of PECAN's one default, `style_normalization="auto"` (issue 15 item 5).

`"auto"` standardises the style encoder's input within the k-means task groups (`"cluster"`) when
the groups lie at least `pecan.config.AUTO_SEPARATION` (5) within-group RMS distances apart and
the labelled styles do not mirror between the groups (label alignment >= `AUTO_ALIGNMENT`, -0.5;
`pecan.clusters.auto_normalization`), else feeds it the pooled and the standardised features side
by side (`"both"`). Separation alone (the rule before) failed on `TUNING`'s first two members;
those three members chose the alignment term and are tuning data now. `FRESH` holds the members
fixed with the rule before any of them was run (another coefficient range, x range, length and
training split). For each member PECAN (the library defaults) is trained with `"cluster"`,
`"both"` and `"pooled"` on the same seeds; the report says what `"auto"` resolves to on each
seed's training set now and before, and what that gives.

    .venv/bin/python benchmarks/bench_auto_heldout.py --seeds 10 --jobs 2 --verify-auto --out results/heldout/auto.csv

Rows (member, normalization, seed, separation, resolved, metric, value) are written as each model
finishes; an existing file is resumed (its finished models are not retrained). `--verify-auto`
also trains `"auto"` itself on the first seed of every member; the report checks it resolved as
the rule says and gave that choice's metrics. `--alignment` trains nothing: it prints, for the
benchmark envs and the members, the separation ratio and the label alignment. The seed controls
the training-set selection and the networks' initialisation (as in `pecan-study benchmark`). One
torch thread per process.
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

from study.benchmark.env_polynomial import PolynomialProvider

NORMALIZATIONS = ("cluster", "both", "pooled")
SHOWN = ("task_accuracy", "monotonicity", "inconsistency_rel", "decoded_agreement", "decoded_out_of_range")
FIELDS = ("member", "normalization", "seed", "separation", "resolved", "metric", "value")


# Tuning data now: run before the rule (separation and label alignment) was set; its results chose it.
TUNING = (
    PolynomialProvider(name="poly4-coef2-3", coef_low=2.0, coef_high=3.0),
    PolynomialProvider(name="poly4-x0-1", x_low=0.0, x_high=1.0),
    PolynomialProvider(name="poly3", dim=3),
)
# The fresh check: fixed (with the rule, AUTO_SEPARATION and AUTO_ALIGNMENT) before any was run.
# poly4-length50 was defined with the tuning members but never run.
FRESH = (
    PolynomialProvider(name="poly4-coefneg", coef_low=-1.5, coef_high=-0.5),
    PolynomialProvider(name="poly4-x05-15", x_low=0.5, x_high=1.5),
    PolynomialProvider(name="poly4-length50", length=50),
    PolynomialProvider(name="poly4-split24"),  # 8 random unlabelled demos per task, not 25 (N_RANDOM)
)
HELDOUT = TUNING + FRESH
N_RANDOM = {"poly4-split24": 8}  # unlabelled demos per task where a member's split is not the env's
DEFAULT_MEMBERS = tuple(m.name for m in HELDOUT)


SEEN_ENVS = ("robot-arm",)  # benchmark envs --members also accepts (tuning data, not held out)


def _providers() -> dict:
    """Name -> provider of every member and of `SEEN_ENVS`."""
    from study.benchmark.envs import get_env

    return {**{m.name: m for m in HELDOUT}, **{n: get_env(n) for n in SEEN_ENVS}}


def n_random(member) -> int:
    """Unlabelled demos per task in `member`'s training set (its own split or the env's default)."""
    return N_RANDOM.get(member.name, getattr(member, "default_n_random_per_task", 4))


def train_one(member: PolynomialProvider, normalization: str, seed: int) -> tuple[float, str, dict[str, float], float]:
    """(separation ratio, resolved normalization, metrics on Ξ, CPU seconds) of one PECAN model."""
    import warnings

    import torch

    from pecan import PecanConfig
    from pecan.methods import get_method, training_labels
    from pecan.training import train_pecan
    from study.benchmark.evaluate import evaluate

    torch.set_num_threads(1)
    cpu = time.process_time()
    provider = member
    data = provider.load()
    spec = get_method("pecan")
    sel = provider.select(data, seed, n_random(provider), spec.selection)
    labels = training_labels(spec, sel.labels, data.task_ids[sel.indices])
    cfg = PecanConfig(n_tasks=data.n_tasks, style_dim=data.style_dim, style_normalization=normalization)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = train_pecan(data.trajectories[sel.indices], labels, cfg, seed, label_corners=data.label_corners)
    metrics = {k: float(v) for k, v in evaluate(model, data, provider, sel).items()}
    return float(model.info.separation), model.config.style_normalization, metrics, time.process_time() - cpu


def label_alignment(provider, seed: int) -> tuple[float, float]:
    """(separation ratio, label alignment) of the env's default training set for `seed`, no
    training: what `train_pecan` computes (`pecan.clusters.separation_ratio`, `label_alignment`)
    before `"auto"` resolves."""
    import numpy as np

    from pecan import PecanConfig
    from pecan.clusters import ClusterStandardizer, label_alignment as alignment_of, separation_ratio
    from pecan.codec import TrajectoryCodec
    from pecan.methods import get_method, training_labels

    data = provider.load()
    spec = get_method("pecan")
    sel = provider.select(data, seed, n_random(provider), spec.selection)
    labels = np.asarray(training_labels(spec, sel.labels, data.task_ids[sel.indices]))
    cfg = PecanConfig(n_tasks=data.n_tasks, style_dim=data.style_dim)
    trajs = data.trajectories[sel.indices]
    codec = TrajectoryCodec.fit(trajs, cfg.seq_len, cfg.representation, cfg.normalization)
    feats = codec.features(trajs)
    std = ClusterStandardizer.fit(feats, data.n_tasks, codec.std, seed)
    groups = std.assign(feats)
    return separation_ratio(feats, groups), alignment_of(std.transform(feats), groups, labels)


def alignment_report(seeds: tuple[int, ...] = (0, 1, 2)) -> None:
    """Print separation and label alignment for the benchmark envs and the held-out members."""
    from study.benchmark.envs import get_env

    import torch

    torch.set_num_threads(1)
    providers = [(n, get_env(n)) for n in ("driving", "platforms", "robot-arm", "polynomial-4", "polynomial-5")]
    providers += [(m.name, m) for m in HELDOUT]
    for name, provider in providers:
        cells = [label_alignment(provider, s) for s in seeds]
        print(f"{name:<16} " + "  ".join(f"seed {s}: sep {a:.2f} align {b:+.2f}" for s, (a, b) in zip(seeds, cells)),
              flush=True)


PECAN_FAMILY = ("pecan", "pecan-paper", "pecan-measured", "ours-l", "ours-x")  # train_pecan's methods


class _Resolved(Exception):
    """Raised in place of training once `"auto"` has resolved (`resolutions`)."""


def resolutions(references: tuple[str, ...] = ("driving", "driving_n_demos", "driving_style_dims", "robot_arm",
                                                 "polynomial_4", "polynomial_5", "platforms", "polynomial_6")) -> None:
    """For every job of each reference result (`results/<name>.json`'s config) whose method trains
    PECAN with `"auto"`: what it resolves to now and by separation alone. Each job runs as the
    benchmark runs it (`study.benchmark.runner.run_job`) until `"auto"` resolves, then stops (no
    training). Prints per reference and method the counts, and every job whose choice changed."""
    import json
    from collections import Counter
    from unittest import mock

    import pecan.training
    from pecan.clusters import auto_normalization
    from pecan.config import AUTO_SEPARATION
    from study.benchmark.envs import get_env
    from study.benchmark.runner import BenchmarkConfig, plan, run_job

    seen: list[tuple[float, float, str]] = []

    def record(separation: float, alignment: float, *limits: float) -> str:
        seen.append((separation, alignment, auto_normalization(separation, alignment, *limits)))
        raise _Resolved

    for ref in references:
        path = Path(f"results/{ref}.json")
        cfg = (json.loads(path.read_text())["config"] if path.exists() else  # not yet run here: its default plan
               {"env": ref.replace("_", "-"), "methods": list(PECAN_FAMILY[:2] + PECAN_FAMILY[3:]), "runs": 20})
        provider = get_env(cfg["env"])
        counts: Counter = Counter()
        changed = []
        with mock.patch.object(pecan.training, "auto_normalization", record):
            for job in plan(BenchmarkConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in cfg.items()})):
                if job.method not in PECAN_FAMILY:
                    continue
                seen.clear()
                run_job(provider, job)
                if not seen:
                    continue  # the method does not train PECAN with "auto"
                sep, align, new = seen[0]
                old = "cluster" if sep >= AUTO_SEPARATION else "both"
                counts[(job.method, old, new)] += 1
                if old != new:
                    changed.append(f"{job} sep {sep:.2f} align {align:+.2f}: {old} -> {new}")
        print(f"{ref}: " + "; ".join(f"{m} {o}->{n} x{c}" for (m, o, n), c in sorted(counts.items())), flush=True)
        for line in changed:
            print("  changed:", line)


def _init() -> None:
    import torch

    torch.set_num_threads(1)


def _done(out: Path) -> set[tuple[str, str, int]]:
    if not out.exists():
        return set()
    with out.open(newline="") as f:
        return {(r["member"], r["normalization"], int(r["seed"])) for r in csv.DictReader(f)}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0 .. N-1 (default 10)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--members", default=",".join(DEFAULT_MEMBERS))
    parser.add_argument("--out", type=Path, default=Path("results/heldout/auto.csv"))
    parser.add_argument("--verify-auto", action="store_true", help="also train 'auto' on the first seed")
    parser.add_argument("--alignment", action="store_true",
                        help="only print each env's separation ratio and label alignment (no training)")
    parser.add_argument("--resolutions", action="store_true",
                        help="only check what 'auto' resolves to in every job of the reference results (no training)")
    args = parser.parse_args(argv)
    if args.resolutions:
        resolutions()
        return
    if args.alignment:
        alignment_report()
        return
    by_name = _providers()
    unknown = [n for n in args.members.split(",") if n not in by_name]
    if unknown:
        parser.error(f"unknown member(s) {unknown}; valid: {sorted(by_name)}")
    members = [by_name[n] for n in args.members.split(",")]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    done = _done(args.out)
    todo = [(m, norm, s) for s in range(args.seeds) for m in members for norm in NORMALIZATIONS
            if (m.name, norm, s) not in done]
    if args.verify_auto:
        todo += [(m, "auto", 0) for m in members if (m.name, "auto", 0) not in done]
    new = not args.out.exists()
    started = time.perf_counter()
    cpu_total = 0.0
    with args.out.open("a", newline="") as f, ProcessPoolExecutor(
        args.jobs, mp_context=get_context("spawn"), initializer=_init
    ) as pool:
        writer = csv.writer(f)
        if new:
            writer.writerow(FIELDS)
        futures = {pool.submit(train_one, *t): t for t in todo}
        for fut in futures:
            member, norm, seed = futures[fut]
            sep, resolved, metrics, cpu = fut.result()
            cpu_total += cpu
            for k, v in metrics.items():
                writer.writerow((member.name, norm, seed, f"{sep:.4f}", resolved, k, repr(v)))
            f.flush()
            print(f"{member.name:<16} {norm:<8} seed {seed:>2} sep {sep:5.2f} -> {resolved:<7} "
                  + "  ".join(f"{k} {metrics[k]:.3f}" for k in SHOWN)
                  + f"  cpu {cpu:.1f}s (load {os.getloadavg()[0]:.1f})", flush=True)
    print(f"{len(todo)} models, {time.perf_counter() - started:.0f} s wall, {cpu_total:.0f} s CPU in the workers")
    report(args.out)


def _choices(member: str, sep: "pd.Series") -> tuple["pd.Series", "pd.Series", "pd.Series"]:
    """Per seed: the label alignment of the training set, what `"auto"` resolves to now
    (`pecan.clusters.auto_normalization`) and what it resolved to by separation alone (before)."""
    import numpy as np
    import pandas as pd

    from pecan.clusters import auto_normalization
    from pecan.config import AUTO_ALIGNMENT, AUTO_SEPARATION

    provider = _providers()[member]
    align = pd.Series([label_alignment(provider, int(s))[1] for s in sep.index], index=sep.index)
    new = pd.Series([auto_normalization(sep[s], align[s], AUTO_SEPARATION, AUTO_ALIGNMENT) for s in sep.index],
                    index=sep.index)
    old = pd.Series(np.where(sep >= AUTO_SEPARATION, "cluster", "both"), index=sep.index)
    return align, new, old


def report(path: Path) -> None:
    """Print the Markdown table: per member (tuning data or fresh) and normalization the mean ± SE
    over seeds, the choice `"auto"` makes on each seed's training set now (separation and label
    alignment) and made before (separation alone), and paired t-tests (scipy) of what `"auto"`
    gives now against each fixed choice and against the old rule."""
    import numpy as np
    import pandas as pd
    from scipy import stats

    df = pd.read_csv(path)
    verified = df[df["normalization"] == "auto"]  # "auto-v1": trained under the separation-only rule
    df = df[df["normalization"].isin(NORMALIZATIONS)]
    tuning = {m.name for m in TUNING}
    print("\n| member | data | separation | alignment | auto → (before) | normalization | "
          + " | ".join(SHOWN) + " |")
    print("|---|---|---|---|---|---|" + "---|" * len(SHOWN))
    tests = []
    for member, g in df.groupby("member", sort=False):
        complete = g.groupby("seed")["normalization"].nunique() == len(NORMALIZATIONS)
        g = g[g["seed"].isin(complete.index[complete])]  # seeds every normalization has finished
        sep = g.groupby("seed")["separation"].first().astype(float)
        align, choice, old = _choices(member, sep)

        def picks(c: pd.Series) -> str:
            return ", ".join(f"{n} {int((c == n).sum())}/{len(c)}" for n in ("cluster", "both") if (c == n).any())

        rows = {norm: g[g["normalization"] == norm].pivot_table(index="seed", columns="metric", values="value")
                for norm in NORMALIZATIONS}
        rows["auto"] = pd.DataFrame([rows[choice[s]].loc[s] for s in sep.index], index=sep.index)
        rows["auto (before)"] = pd.DataFrame([rows[old[s]].loc[s] for s in sep.index], index=sep.index)
        kind = "tuning" if member in tuning or member in SEEN_ENVS else "fresh"
        for seed, v in verified[verified["member"] == member].groupby("seed"):
            resolved = v["resolved"].iloc[0]
            same = np.allclose(v.set_index("metric")["value"], rows[resolved].loc[seed].reindex(v["metric"]))
            tests.append(f"  {member} seed {seed}: 'auto' trained resolved to {resolved} (rule: {choice[seed]}), "
                         f"metrics {'equal' if same else 'DIFFER from'} the {resolved} run's")
        for norm in ("auto", "auto (before)", *NORMALIZATIONS):
            t = rows[norm]
            cells = [f"{t[m].mean():.3f} ± {t[m].std(ddof=1) / np.sqrt(len(t)):.3f}" for m in SHOWN]
            print(f"| {member} | {kind} | {sep.min():.2f}–{sep.max():.2f} | {align.min():+.2f} to {align.max():+.2f} | "
                  f"{picks(choice)} ({picks(old)}) | {norm} | " + " | ".join(cells) + " |")
        from study.benchmark.references import reference_rows

        refs = reference_rows(_providers()[member], len(sep)).pivot_table(
            index=["method", "run"], columns="metric", values="value")
        for kind, t in refs.groupby(level="method", sort=False):  # floor (random, corner) and ceiling
            print(f"| {member} | {kind} | | | | | " + " | ".join(f"{t[m].mean():.3f}" for m in SHOWN) + " |")
        for metric in ("monotonicity", "decoded_agreement", "task_accuracy"):
            a = rows["auto"][metric].to_numpy()
            for other in ("auto (before)", *NORMALIZATIONS):
                b = rows[other][metric].reindex(sep.index).to_numpy()
                if np.allclose(a, b):
                    tests.append(f"  {member} {metric}: auto = {other} on every seed")
                    continue
                r = stats.ttest_rel(a, b)
                tests.append(f"  {member} {metric}: auto {a.mean():.3f} vs {other} {b.mean():.3f}, paired "
                             f"t({len(a) - 1}) = {r.statistic:.2f}, p = {r.pvalue:.2g}, auto higher in "
                             f"{int((a > b).sum())}/{len(a)}")
    print("\n".join(["", *tests]))


if __name__ == "__main__":
    main()
