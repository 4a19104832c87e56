"""CPU seconds of one benchmark run of an env: every method trained and scored once, on one core.

    SDL_VIDEODRIVER=offscreen taskset -c 0 .venv/bin/python benchmarks/speed/bench_env_run.py \
        --env polynomial-6 --seed 0 --repeats 3

For each repeat and each method (the benchmark's default list unless `--methods`), runs the
benchmark's own `run_job` for run 0 with training-set seed `--seed` in this process with one torch
thread, and prints one JSON line: the method, CPU seconds of training and of evaluation
(`time.process_time` around each; the evaluation of the first job also pays one-off imports) and a
hash of the job's metrics, so two trees compared side by side can be seen to compute the same rows.
Then the median per method and of the whole run over the repeats.

To compare two commits, export the old one to a second tree and run this file with
`PYTHONPATH=<old tree>`, alternating with the current tree (the host's speed drifts by up to ~30 %
over minutes, so only alternating batches give a ratio). A full comparison's wall time with
`--jobs 2` is about half the summed CPU of its 20 runs, plus ~16 % because two jobs on this VM's two
cores slow each other.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import statistics
import time
import warnings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="polynomial-6", help="default polynomial-6, the largest env")
    parser.add_argument("--seed", type=int, default=0, help="training-set seed of the run (default 0)")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--methods", default=None, help="comma-separated (default: the benchmark's list)")
    args = parser.parse_args()
    if args.repeats < 1:
        raise SystemExit(f"--repeats must be >= 1; got {args.repeats}")

    import torch

    from study.benchmark.envs import get_env
    from study.benchmark.runner import Job, run_job
    from study.cli.benchmark_cmd import DEFAULT_METHODS

    warnings.simplefilter("ignore")
    torch.set_num_threads(1)
    provider = get_env(args.env)
    data = provider.load()
    methods = args.methods.split(",") if args.methods else DEFAULT_METHODS.split(",")
    totals: dict[str, list[float]] = {m: [] for m in methods}
    runs: list[float] = []
    for repeat in range(args.repeats):
        run_total = 0.0
        for method in methods:
            started = time.process_time()
            result = run_job(provider, Job(method, 0, args.seed), data=data)
            cpu = time.process_time() - started
            if result.error:
                raise SystemExit(f"{method} failed: {result.error}")
            digest = hashlib.sha256(json.dumps(result.metrics, sort_keys=True).encode()).hexdigest()[:12]
            print(json.dumps({"repeat": repeat, "method": method, "cpu_s": round(cpu, 3),
                              "train_s": round(result.train_seconds, 3), "eval_s": round(result.eval_seconds, 3),
                              "metrics_sha": digest}), flush=True)
            totals[method].append(cpu)
            run_total += cpu
        runs.append(run_total)
    summary = {m: round(statistics.median(v), 3) for m, v in totals.items()}
    print(json.dumps({"env": args.env, "median_cpu_s": summary, "run_cpu_s": [round(r, 2) for r in runs],
                      "run_median_cpu_s": round(statistics.median(runs), 2)}))


if __name__ == "__main__":
    main()
