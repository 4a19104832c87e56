"""Seconds to train and score one model per method on each benchmark env (issue 15's envs).

For every env given (default: the five of issue 15) and every method, trains one model with seed 0
on the env's default training set (one torch thread, this process) and scores it on the full set
Ξ, printing the training and evaluation seconds (wall clock), the CPU seconds of the whole job (what
a loaded machine inflates least) and a few metrics. One seed only: these are
speed figures and a smoke check, not results (the benchmark's 20 runs are).

    .venv/bin/python benchmarks/speed/bench_envs.py [--envs robot-arm,polynomial-4] [--methods pecan,segma]

The machine is shared: the load average is printed alongside.
"""

from __future__ import annotations

import argparse
import os
import time

ENVS = ("robot-arm", "polynomial-4", "platforms", "polynomial-5", "polynomial-6")
METHODS = ("pecan", "ours-l", "ours-x", "segma", "jointvae-low", "jointvae-high")
SHOWN = ("task_accuracy", "monotonicity", "inconsistency_rel", "decoded_agreement", "decoded_monotonicity")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", default=",".join(ENVS))
    parser.add_argument("--methods", default=",".join(METHODS))
    args = parser.parse_args()
    import torch

    from study.benchmark.envs import get_env
    from study.benchmark.runner import Job, run_job

    torch.set_num_threads(1)
    print(f"{'env':<13} {'method':<14} {'train s':>8} {'eval s':>7} {'cpu s':>7}  " + "  ".join(SHOWN))
    for env in args.envs.split(","):
        provider = get_env(env)
        for method in args.methods.split(","):
            cpu = time.process_time()
            res = run_job(provider, Job(method, 0, 0))
            cpu = time.process_time() - cpu
            if res.error:
                print(f"{env:<13} {method:<14} FAILED {res.error.splitlines()[0]}")
                continue
            cells = "  ".join(f"{res.metrics[m]:.3f}" for m in SHOWN)
            print(f"{env:<13} {method:<14} {res.train_seconds:8.1f} {res.eval_seconds:7.1f} {cpu:7.1f}  {cells}"
                  f"   (load {os.getloadavg()[0]:.1f}, {time.strftime('%H:%M:%S')})", flush=True)


if __name__ == "__main__":
    main()
