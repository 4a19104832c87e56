"""PECAN quality over seeds on the driving data set, and its training and decoding speed.

    .venv/bin/python benchmarks/experiments/bench_pecan.py                      # 20 seeds, pecan + ours-l
    .venv/bin/python benchmarks/experiments/bench_pecan.py --seeds 5 --methods pecan,ours-l,ours-x \
        --config '{"representation": "deltas"}' --jobs 2

Per seed: the benchmark's training set (`select_training_set`: 4 extremes + 4 random per task,
16 demos; Ours-X gets intermediate labels), train, then the SPEC §3 metrics on the full
352-trajectory set (inconsistency groups by the commanded style; monotonicity and
disentanglement use the measured style). Prints mean ± SE per method and metric, the paired
PECAN-vs-Ours-L inconsistency comparison, training wall time per run (one torch thread), and
the median time to decode every task for one z.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from pecan import PecanConfig, train_pecan  # noqa: E402
from pecan.ablations import train_ours_l, train_ours_x  # noqa: E402
from pecan.metrics import (  # noqa: E402
    disentanglement,
    inconsistency,
    monotonicity,
    task_accuracy,
    trajectory_error,
)

TRAINERS = {"pecan": train_pecan, "ours-l": train_ours_l, "ours-x": train_ours_x}
METRICS = ("task_accuracy", "trajectory_error", "inconsistency", "monotonicity", "disentanglement", "train_s")


def _dataset():
    from study.datasets.driving import load_or_build_driving_dataset

    return load_or_build_driving_dataset()


def run_one(method: str, seed: int, overrides: dict) -> dict[str, float]:
    """Train `method` on seed `seed`'s training set; metrics on the full set."""
    import warnings

    from study.datasets.driving import select_training_set

    ds = _dataset()
    mode = "intermediate" if method == "ours-x" else "extremes"
    sel = select_training_set(ds, seed, n_random_per_task=4, label_mode=mode)
    cfg = PecanConfig(n_tasks=len(ds.tasks), style_dim=2, **overrides)
    started = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TRAINERS[method](ds.states[sel.indices], sel.labels, cfg, seed)
    train_s = time.perf_counter() - started
    z = model.encode_styles(ds.states)
    return {
        "task_accuracy": task_accuracy(model.encode_tasks(ds.states), ds.task_ids),
        "trajectory_error": trajectory_error(ds.states, model.reconstruct(ds.states)),
        "inconsistency": inconsistency(z, ds.commanded, ds.task_ids),
        "monotonicity": monotonicity(z, ds.measured),
        "disentanglement": disentanglement(z, ds.measured),
        "train_s": train_s,
        "steps": float(model.info.steps),
    }


def decode_timing(overrides: dict, repeats: int = 7, calls: int = 200) -> tuple[float, float]:
    """(median ms per decode(z) of all tasks, median ms per decode(z, task=0))."""
    from study.datasets.driving import select_training_set

    ds = _dataset()
    sel = select_training_set(ds, 0)
    cfg = PecanConfig(n_tasks=2, style_dim=2, **{**overrides, "max_steps": 50})
    model = train_pecan(ds.states[sel.indices], sel.labels, cfg, 0)
    rng = np.random.default_rng(0)
    out = []
    for task in (None, 0):
        runs = []
        for _ in range(repeats):
            zs = rng.uniform(-1, 1, (calls, 2))
            t0 = time.perf_counter()
            for z in zs:
                model.decode(z, task=task)
            runs.append((time.perf_counter() - t0) / calls * 1e3)
        out.append(float(np.median(runs)))
    return out[0], out[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--methods", default="pecan,ours-l")
    parser.add_argument("--config", default="{}", help="JSON overrides of PecanConfig fields")
    parser.add_argument("--jobs", type=int, default=1, help="parallel processes (timings get noisier)")
    parser.add_argument("--verbose", action="store_true", help="print every run")
    args = parser.parse_args(argv)
    overrides = json.loads(args.config)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in methods if m not in TRAINERS]
    if unknown:
        parser.error(f"unknown methods {unknown}; valid: {sorted(TRAINERS)}")
    jobs = [(m, s) for m in methods for s in range(args.seeds)]
    print(f"driving data set, {args.seeds} seeds, methods {methods}, config overrides {overrides}")
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(run_one, *zip(*jobs), [overrides] * len(jobs)))
    table: dict[str, list[dict[str, float]]] = {m: [] for m in methods}
    for (m, s), r in zip(jobs, results):
        table[m].append(r)
        if args.verbose:
            print(f"  {m:7s} seed {s:2d} " + " ".join(f"{k}={v:.4g}" for k, v in r.items()))
    print(f"{'method':8s} " + " ".join(f"{k:>18s}" for k in METRICS))
    for m in methods:
        cells = []
        for k in METRICS:
            v = np.array([r[k] for r in table[m]])
            cells.append(f"{v.mean():9.4f} ± {v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else 0:6.4f}")
        print(f"{m:8s} " + " ".join(f"{c:>18s}" for c in cells))
        times = [r["train_s"] for r in table[m]]
        print(f"{'':8s} train s: median {np.median(times):.2f}, max {max(times):.2f}; "
              f"min task accuracy {min(r['task_accuracy'] for r in table[m]):.3f}; "
              f"median steps {np.median([r['steps'] for r in table[m]]):.0f}")
    if "pecan" in table and "ours-l" in table:
        from scipy.stats import ttest_rel

        a = np.array([r["inconsistency"] for r in table["pecan"]])
        b = np.array([r["inconsistency"] for r in table["ours-l"]])
        test = ttest_rel(a, b) if len(a) > 1 else None
        print(f"inconsistency pecan < ours-l in {int((a < b).sum())}/{len(a)} seeds; mean paired "
              f"difference {np.mean(a - b):.4f}" + (f", paired t p={test.pvalue:.2g}" if test else ""))
    full, one = decode_timing(overrides)
    print(f"decode one z, all tasks: median {full:.3f} ms; one task: {one:.3f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
