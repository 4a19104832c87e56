"""PECAN's default training against the paper's procedure on the same demos (issue 35 item 3).

    SDL_VIDEODRIVER=offscreen taskset -c 0 .venv/bin/python benchmarks/speed/bench_train_speed.py [--seeds 0,1,2]

For each seed s: the benchmark's training selection of run s on driving (16 demos: the 4 extremes
and 4 random demos per task, `study.benchmark.runner.training_selection`), trained in this one
process on one torch thread by
  - the library default (`PecanConfig(n_tasks=2, style_dim=2)`, corners declared by the data), and
  - the paper's procedure as its reference code runs it (`PecanConfig.paper(2, 2)`: Adam 8e-4,
    minibatches of 8, 6000 epochs, one initialisation),
alternately, so drift in the machine's speed hits both alike. Times are CPU seconds
(`time.process_time`) after one untimed warm-up of each (imports, allocator growth). Both models
are then scored by the benchmark's `evaluate` on the full 352-trajectory set, so a speed gain that
costs quality shows. Prints one JSON line per training, then the median seconds of each, their
ratio (paper / default; goal >= 10), the metric means side by side, and a hash of the last
default model's weights (unchanged by work on speed alone).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.append(str(Path(__file__).resolve().parents[1]))  # benchmarks/: the helpers both folders share
from _seeds import parse_seeds  # noqa: E402

METRICS = ("task_accuracy", "monotonicity", "inconsistency", "trajectory_error", "decoded_agreement",
           "decoded_monotonicity")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2", help="training selections / model seeds (comma-separated)")
    args = parser.parse_args()
    seeds = parse_seeds(args.seeds)

    import torch

    from pecan import PecanConfig, train_pecan
    from study.benchmark.envs import get_env
    from study.benchmark.evaluate import evaluate
    from study.benchmark.runner import training_selection

    warnings.simplefilter("ignore")
    torch.set_num_threads(1)
    env = get_env("driving")
    data = env.load()
    configs = {"default": PecanConfig(n_tasks=data.n_tasks, style_dim=data.style_dim),
               "paper": PecanConfig.paper(data.n_tasks, data.style_dim)}

    def train(cfg: PecanConfig, seed: int) -> object:
        sel = training_selection(env, data, seed)
        return train_pecan(data.trajectories[sel.indices], sel.labels, cfg, seed, label_corners=data.label_corners)

    for cfg in configs.values():  # warm-up
        train(cfg.replace(max_steps=20), 0)
    seconds: dict[str, list[float]] = {name: [] for name in configs}
    scores: dict[str, list[dict[str, float]]] = {name: [] for name in configs}
    model = None
    for seed in seeds:
        for name, cfg in configs.items():
            started = time.process_time()
            model = train(cfg, seed)
            seconds[name].append(time.process_time() - started)
            sel = training_selection(env, data, seed)
            scores[name].append({m: float(v) for m, v in evaluate(model, data, env, sel).items() if m in METRICS})
            print(json.dumps({"config": name, "seed": seed, "cpu_s": round(seconds[name][-1], 3),
                              **{m: round(v, 4) for m, v in scores[name][-1].items()}}), flush=True)
            if name == "default":
                digest = hashlib.sha256()
                for key, tensor in model.net.state_dict().items():
                    digest.update(key.encode())
                    digest.update(tensor.numpy().tobytes())
    median = {name: statistics.median(s) for name, s in seconds.items()}
    print(json.dumps({"median_cpu_s": {k: round(v, 3) for k, v in median.items()},
                      "ratio_paper_over_default": round(median["paper"] / median["default"], 2),
                      "goal_ratio": 10, "seeds": seeds, "default_weights_sha": digest.hexdigest()[:16]}))
    print(f"\nmetric means over {len(seeds)} seeds: default, paper")
    for m in METRICS:
        a = [r[m] for r in scores["default"] if m in r]
        b = [r[m] for r in scores["paper"] if m in r]
        if a and b:
            print(f"  {m:22s} {np.nanmean(a):9.4f} {np.nanmean(b):9.4f}")


if __name__ == "__main__":
    main()
