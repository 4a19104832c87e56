"""CPU seconds of one default PECAN training on 16 driving demos (issue 14's <= 5 s on one core).

    SDL_VIDEODRIVER=offscreen taskset -c 0 .venv/bin/python benchmarks/bench_train_speed.py --repeats 3

The training set is the benchmark's run-0 selection (4 extremes + 4 random demos per task, seed 0),
the config the library default (`PecanConfig(n_tasks=2, style_dim=2)`, corners declared by the data
set), one torch thread. One untimed warm-up training first (one-off imports and allocator growth),
then `--repeats` timed ones (`time.process_time`); prints each, their minimum and median, and a hash
of the trained weights, which must not change when only speed is worked on.

This VM's speed drifts by up to ~30 % over minutes: compare two commits by alternating fresh
processes of this script from each tree (`PYTHONPATH=<tree>`), not by one batch each.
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
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    if args.repeats < 1:
        raise SystemExit(f"--repeats must be >= 1; got {args.repeats}")

    import torch

    from pecan import PecanConfig, train_pecan
    from study.benchmark.envs import get_env

    warnings.simplefilter("ignore")
    torch.set_num_threads(1)
    env = get_env("driving")
    data = env.load()
    sel = env.select(data, 0, 4, "extremes")
    demos = data.trajectories[sel.indices]
    cfg = PecanConfig(n_tasks=2, style_dim=2)

    def train() -> object:
        return train_pecan(demos, sel.labels, cfg, 0, label_corners=data.label_corners)

    train()
    seconds = []
    for _ in range(args.repeats):
        started = time.process_time()
        model = train()
        seconds.append(time.process_time() - started)
    digest = hashlib.sha256()
    for name, tensor in model.net.state_dict().items():
        digest.update(name.encode())
        digest.update(tensor.numpy().tobytes())
    print(json.dumps({"cpu_s": [round(s, 3) for s in seconds], "min_cpu_s": round(min(seconds), 3),
                      "median_cpu_s": round(statistics.median(seconds), 3),
                      "weights_sha": digest.hexdigest()[:16]}))


if __name__ == "__main__":
    main()
