"""SeGMA's minibatch Cramér–Wold term against the full batch, paired by seed (issue 15).

On training sets larger than `SegmaConfig.cw_batch` (128) demos SeGMA takes the Cramér–Wold term
on a minibatch; `cw_batch=0` forces the full batch. This trains SeGMA with the chosen `--cw-batch`
on an env's default training set for the given seeds (the benchmark's selection and scoring:
`provider.select`, `study.benchmark.evaluate.evaluate`), appends the rows to `--out` in the
benchmark's long format, and compares them with the `segma` rows of a reference CSV (`--against`,
e.g. the committed `results/polynomial_5.csv`, made with the minibatch) by a paired t-test
(pingouin) and a Wilcoxon signed-rank test (scipy) per metric.

    .venv/bin/python benchmarks/experiments/bench_segma_minibatch.py --env polynomial-5 --cw-batch 0 \
        --seeds 0,1,2,3,4 --jobs 2 --out results/segma_minibatch/polynomial_5_fullbatch.csv \
        --against results/polynomial_5.csv

Finished seeds already in `--out` are not rerun (`--compare-only` skips training altogether).
Prints per-model CPU seconds and the load average (the machine is shared).
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

SHOWN = ("task_accuracy", "monotonicity", "inconsistency_rel", "trajectory_error", "disentanglement",
         "decoded_agreement", "decoded_monotonicity", "decoded_out_of_range")


def train_one(env: str, seed: int, cw_batch: int) -> tuple[int, dict[str, float], float, float]:
    """Train SeGMA (cw_batch as given) on the env's default selection for `seed`; score it on Ξ.
    Returns (seed, metrics, CPU s, wall s)."""
    import warnings

    import torch

    from pecan.baselines.segma import SegmaConfig, train_segma
    from pecan.methods import get_method, training_labels
    from study.benchmark.envs import get_env
    from study.benchmark.evaluate import evaluate
    from study.benchmark.runner import training_selection

    torch.set_num_threads(1)
    cpu, wall = time.process_time(), time.perf_counter()
    provider = get_env(env)
    data = provider.load()
    spec = get_method("segma")
    sel = training_selection(provider, data, seed, label_mode=spec.selection)
    labels = training_labels(spec, sel.labels, data.task_ids[sel.indices])
    cfg = SegmaConfig(n_tasks=data.n_tasks, style_dim=data.style_dim, cw_batch=cw_batch)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = train_segma(data.trajectories[sel.indices], labels, cfg, seed)
        metrics = {k: float(v) for k, v in evaluate(model, data, provider, sel).items()}
    return seed, metrics, time.process_time() - cpu, time.perf_counter() - wall


def read_rows(path: Path, method: str | None = None) -> dict[int, dict[str, float]]:
    """seed -> metric -> value from a long-format benchmark CSV (rows of `method` if given)."""
    out: dict[int, dict[str, float]] = {}
    if not path.exists():
        return out
    with path.open() as fh:
        for row in csv.DictReader(fh):
            if method is None or row["method"] == method:
                out.setdefault(int(row["seed"]), {})[row["metric"]] = float(row["value"])
    return out


def compare(new: dict[int, dict[str, float]], ref: dict[int, dict[str, float]], label: str) -> None:
    """Paired comparison per metric over the seeds in both (prints a Markdown table)."""
    import numpy as np
    import pingouin as pg
    from scipy.stats import wilcoxon

    seeds = sorted(set(new) & set(ref))
    print(f"\n{len(seeds)} paired seeds {seeds}: {label} (a) vs reference segma rows (b)\n")
    print("| metric | a mean | b mean | mean a − b | paired t, p | Wilcoxon p | a > b in |")
    print("|---|---|---|---|---|---|---|")
    for m in SHOWN:
        pairs = [(new[s][m], ref[s][m]) for s in seeds if m in new[s] and m in ref[s]]
        if len(pairs) < 2:
            continue
        a, b = np.array(pairs).T
        d = a - b
        if np.allclose(d, 0):
            t_cell, w_cell = "— (identical)", "—"
        else:
            t = pg.ttest(a, b, paired=True)
            t_cell = f"t = {float(t['T'].iloc[0]):.2f}, p = {float(t['p_val'].iloc[0]):.3g}"
            w_cell = f"{wilcoxon(a, b).pvalue:.3g}"
        print(f"| {m} | {a.mean():.3f} | {b.mean():.3f} | {d.mean():+.3f} | {t_cell} | {w_cell} "
              f"| {int((d > 0).sum())} / {len(d)} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="polynomial-5")
    parser.add_argument("--cw-batch", type=int, default=0, help="0 = full batch (default), else the minibatch size")
    parser.add_argument("--seeds", default="0,1,2,3,4")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--against", type=Path, help="reference benchmark CSV with segma rows")
    parser.add_argument("--compare-only", action="store_true")
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    done = read_rows(args.out)
    todo = [s for s in seeds if s not in done] if not args.compare_only else []
    if todo:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        new_file = not args.out.exists()
        with args.out.open("a", newline="") as fh, ProcessPoolExecutor(max_workers=args.jobs) as pool:
            writer = csv.writer(fh)
            if new_file:
                writer.writerow(["env", "method", "run", "seed", "metric", "value"])
            method = f"segma-cw{args.cw_batch}"
            futures = [pool.submit(train_one, args.env, s, args.cw_batch) for s in todo]
            for fut in futures:
                seed, metrics, cpu, wall = fut.result()
                for m, v in metrics.items():
                    writer.writerow([args.env, method, seed, seed, m, repr(v)])
                fh.flush()
                shown = ", ".join(f"{m} {metrics[m]:.3f}" for m in SHOWN[:3])
                print(f"seed {seed}: {cpu:.0f} CPU s, {wall:.0f} s wall (load {os.getloadavg()[0]:.1f}); {shown}",
                      flush=True)
    if args.against is not None:
        compare(read_rows(args.out), read_rows(args.against, "segma"), f"{args.env} SeGMA cw_batch={args.cw_batch}")


if __name__ == "__main__":
    main()
