"""The group challenger (`PecanConfig.group_challenger`): what each restart does, which jobs it can
change, and the rows it changed. docs/pecan.md, "The group challenger", records the results.

    SDL_VIDEODRIVER=offscreen .venv/bin/python benchmarks/diag_group_challenger.py restarts --env robot-arm --seeds 13,9
    SDL_VIDEODRIVER=offscreen .venv/bin/python benchmarks/diag_group_challenger.py scope driving,platforms,robot_arm_n_demos
    SDL_VIDEODRIVER=offscreen .venv/bin/python benchmarks/diag_group_challenger.py rows polynomial_4 [--splice]

restarts: trains the benchmark's PECAN on each seed's training selection with and without the
  challenger and prints every restart's final loss and its demos' latent tasks (argmax, no noise)
  beside their true tasks.
scope: for every PECAN-family job of each named reference result (`results/<name>.json`'s config,
  sweeps included), runs the job as the benchmark does up to the point where `train_pecan` fits its
  task groups (no training) and counts the jobs whose k-means groups split the demos as their true
  tasks do. Where they do, a model whose task accuracy is 1 splits the demos as the groups do and
  never meets a challenger: only rows with task accuracy below 1 can change.
rows: re-runs the PECAN-family jobs of a reference whose stored task accuracy is below 1 (two
  processes) and prints which changed. --splice writes their new values into the CSV in place and
  their timings into the sidecar (the jobs are independent and deterministic: the same rows a full
  re-run would write), recording the spliced jobs under "spliced" in the sidecar.
"""

from __future__ import annotations

import argparse
import csv
import math
import warnings
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from _group_fits import FAMILY, group_fits, reference_config



def restarts(env: str, seeds: list[int]) -> None:
    import torch

    import pecan.training as training
    from pecan import PecanConfig
    from study.benchmark.envs import get_env
    from study.benchmark.runner import training_selection

    torch.set_num_threads(1)
    provider = get_env(env)
    data = provider.load()
    real = training.train_restarts
    for seed in seeds:
        sel = training_selection(provider, data, seed)
        demos, tasks = data.trajectories[sel.indices], data.task_ids[sel.indices]
        for challenger in (False, True):
            lines: list[str] = []

            def spy(seed_, n_restarts, max_steps, build, fit, score, *args, **kwargs):
                def scored(net):
                    out = score(net)
                    x = torch.from_numpy(net_codec["codec"].features(demos))
                    with torch.no_grad():
                        latent = net.task_logits(x).argmax(-1).tolist()
                    lines.append(f"    loss {float(out[0]):.2e}  latent tasks {latent}")
                    return out
                return real(seed_, n_restarts, max_steps, build, fit, scored, *args, **kwargs)

            net_codec: dict[str, Any] = {}
            real_fit = training.TrajectoryCodec.fit

            def codec_fit(*args, **kwargs):
                net_codec["codec"] = real_fit(*args, **kwargs)
                return net_codec["codec"]

            cfg = PecanConfig(n_tasks=data.n_tasks, style_dim=data.style_dim, group_challenger=challenger)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                training.train_restarts, training.TrajectoryCodec.fit = spy, staticmethod(codec_fit)
                try:
                    model = training.train_pecan(demos, sel.labels, cfg, seed, label_corners=data.label_corners)
                finally:
                    training.train_restarts, training.TrajectoryCodec.fit = real, staticmethod(real_fit)
            print(f"seed {seed}, group_challenger={challenger}: chosen restart {model.info.restart} "
                  f"(true tasks {tasks.tolist()})", flush=True)
            print("\n".join(lines), flush=True)


def scope(references: list[str]) -> None:
    from pecan.clusters import same_partition

    def groups_are_tasks(fit, feats, everything, tasks) -> bool:
        return same_partition(fit("states").assign(feats), tasks)

    for ref in references:
        counts: Counter = Counter()
        for job, out in group_fits(ref, groups_are_tasks):
            counts[(job.method, "groups are the tasks" if out else "groups are not the tasks")] += 1
        print(ref, dict(counts), flush=True)


def _run(args: tuple[str, tuple]) -> tuple[tuple, Any]:
    import torch

    from study.benchmark.envs import get_env
    from study.benchmark.runner import plan, run_job

    torch.set_num_threads(1)
    ref, key = args
    cfg = reference_config(ref)
    job = next(j for j in plan(cfg) if j.key(cfg.sweep_columns) == key)
    return key, run_job(get_env(cfg.env), job, cfg.max_steps)


def rows(ref: str, splice: bool) -> None:
    from study.benchmark import store

    path = Path(f"results/{ref}.csv")
    with path.open(newline="") as f:
        table = list(csv.DictReader(f))
    header = list(table[0])
    cols = reference_config(ref).sweep_columns

    def key(row: dict) -> tuple:
        return (row["method"], int(row["run"]), *(int(row[c]) for c in cols))

    keys = sorted({key(r) for r in table if r["method"] in FAMILY and r["metric"] == "task_accuracy"
                   and float(r["value"]) < 1.0})
    print(f"{ref}: {len(keys)} PECAN-family jobs below task accuracy 1", flush=True)
    with ProcessPoolExecutor(2) as pool:
        results = list(pool.map(_run, [(ref, k) for k in keys]))
    changed = {}
    for k, res in results:
        if res.error:
            raise SystemExit(f"job {k} failed: {res.error}")
        old = {r["metric"]: float(r["value"]) for r in table if key(r) == k}
        if set(old) != {m for m, v in res.metrics.items() if math.isfinite(v)}:
            raise SystemExit(f"job {k} gives other metrics than its stored rows")
        moved = {m: (old[m], res.metrics[m]) for m in old if old[m] != res.metrics[m]}
        if moved:
            changed[k] = res
        shown = {m: f"{a:.3f} -> {b:.3f}" for m, (a, b) in moved.items()
                 if m in ("task_accuracy", "inconsistency", "monotonicity", "decoded_agreement")}
        print(f"  {k}: {'changed ' + str(shown) if moved else 'same bits'}", flush=True)
    if not (splice and changed):
        return
    for r in table:
        if key(r) in changed:
            r["value"] = repr(changed[key(r)].metrics[r["metric"]])
    with path.open("w", newline="") as f:  # the benchmark's own format (study.benchmark.store)
        writer = csv.DictWriter(f, fieldnames=header, lineterminator="\n")
        writer.writeheader()
        writer.writerows(table)
    side = store.read_sidecar(path) or {}
    for t in side.get("timings", []):
        k = (t["method"], int(t["run"]), *(int(t[c]) for c in cols))
        if k in changed:
            t.update(train_seconds=changed[k].train_seconds, eval_seconds=changed[k].eval_seconds,
                     cpu_seconds=changed[k].cpu_seconds)
    side.setdefault("spliced", []).append({"by": "benchmarks/diag_group_challenger.py rows",
                                           "jobs": [list(k) for k in changed]})
    store.write_sidecar(path, side)
    print(f"spliced {len(changed)} jobs into {path}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    p = sub.add_parser("restarts")
    p.add_argument("--env", required=True)
    p.add_argument("--seeds", required=True, help="comma-separated training-set seeds")
    p = sub.add_parser("scope")
    p.add_argument("references", help="comma-separated result names, e.g. driving,robot_arm_n_demos")
    p = sub.add_parser("rows")
    p.add_argument("reference")
    p.add_argument("--splice", action="store_true")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    if args.what == "restarts":
        restarts(args.env, [int(s) for s in args.seeds.split(",")])
    elif args.what == "scope":
        scope(args.references.split(","))
    else:
        rows(args.reference, args.splice)


if __name__ == "__main__":
    main()
