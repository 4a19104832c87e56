"""CPU seconds of one SeGMA / Joint VAE training on the benchmark's training selection (issue 35 item 6).

    SDL_VIDEODRIVER=offscreen taskset -c 0 .venv/bin/python benchmarks/speed/bench_baselines_speed.py \
        [--envs polynomial-4,polynomial-5,platforms] [--methods segma,jointvae-low,jointvae-high] \
        [--seeds 0,1,2] [--profile OUT.prof]

For each env, method and seed: the training selection of benchmark run `seed`
(`study.benchmark.runner.training_selection` with the method's label mode, `training_labels`),
trained by the method as the benchmark's default comparison trains it (`pecan.methods.get_method`),
on one torch thread, timed in CPU seconds (`time.process_time`) after one untimed short warm-up.
Prints one JSON line per training (CPU s, steps of the chosen restart, restarts trained, a sha256 of
the model's weights: equal hashes mean bit-identical weights on this CPU), then per env and method
the median CPU s and, where `BEFORE` holds a figure, the one measured before the speed work.
`--profile` writes a cProfile of everything timed (read it with `python -m pstats`).

`BEFORE`: median CPU s of seeds 0, 1, 2 and the weight hashes of the code before the speed work
(main at 93fa271), measured with this script on 25 Dec 2026 on an AMD EPYC host (2 shared cores,
load average 0.1 -> 1.5), one torch thread, `taskset -c 0`. A line's "same_weights" compares its hash
with that recording: meaningful on that host only (other CPUs give other float bits). CPU seconds
on a shared machine move by +-30 % with the load (the same code measured 9 and 16 CPU s a model
minutes apart), so compare before and after in one sitting: `PYTHONPATH=<old checkout>` then
`PYTHONPATH=<new>`, alternately, and read the medians side by side; or time the two versions'
steps alternated in one process (`benchmarks/diag_segma_step_ab.py`, SeGMA's step; the script is at
commit cc7261e: `git show cc7261e:benchmarks/diag_segma_step_ab.py`).
"""

from __future__ import annotations

import argparse
import cProfile
import hashlib
import json
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

sys.path.append(str(Path(__file__).resolve().parents[1]))  # benchmarks/: the helpers both folders share
from _seeds import parse_seeds  # noqa: E402

# (env, method) -> (median CPU s of seeds 0,1,2, {seed: weights sha256[:16]}) before the speed work
BEFORE: dict[tuple[str, str], tuple[float, dict[int, str]]] = {
    ("polynomial-4", "segma"): (8.96, {0: "7875d8e7e3541404", 1: "0147292102227983", 2: "da514c2b3784fc14"}),
    ("polynomial-4", "jointvae-low"): (9.80, {0: "3b7239b6f9f7aa5c", 1: "aff4e1374e91a77e", 2: "af8b8fb2d6991115"}),
    ("polynomial-4", "jointvae-high"): (2.25, {0: "d1ca067c027e0598", 1: "633388a19ae61a59", 2: "0c2b2cd3891ef5e3"}),
    ("platforms", "segma"): (7.34, {0: "d29665a8d41b236a", 1: "8c7a3989a45067c1", 2: "b0f068e92fd0a684"}),
    ("platforms", "jointvae-low"): (6.37, {0: "894869f80378b381", 1: "ebfb593bba73f3a2", 2: "a4a2768cf0cf1df1"}),
    ("platforms", "jointvae-high"): (3.71, {0: "ace896b80e8c761e", 1: "f9d2dfb8c460f245", 2: "62a3cd775da0746b"}),
    ("polynomial-5", "segma"): (8.96, {0: "ebf4f7c8c3a21eff", 1: "7249d730331dc316", 2: "625e84b1ae2af2f6"}),
    ("polynomial-5", "jointvae-low"): (13.31, {0: "b90bd5eb00d352f8", 1: "0b83f978953cf8dd", 2: "79887070c405eeda"}),
    ("polynomial-5", "jointvae-high"): (3.32, {0: "41206fa4526f01f8", 1: "e6a681bb127306bd", 2: "5672aa712ce9be03"}),
}


def weights_hash(model: object) -> str:
    """sha256[:16] over the network's state_dict (names and float bits)."""
    digest = hashlib.sha256()
    for key, tensor in model.net.state_dict().items():  # type: ignore[attr-defined]
        digest.update(key.encode())
        digest.update(tensor.detach().contiguous().numpy().tobytes())
    return digest.hexdigest()[:16]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", default="polynomial-4,polynomial-5,platforms")
    parser.add_argument("--methods", default="segma,jointvae-low,jointvae-high")
    parser.add_argument("--seeds", default="0,1,2", help="benchmark runs / model seeds (comma-separated)")
    parser.add_argument("--profile", help="write a cProfile of the timed trainings to this file")
    args = parser.parse_args()
    seeds = parse_seeds(args.seeds)

    import torch

    from pecan.methods import get_method, training_labels
    from study.benchmark.envs import get_env
    from study.benchmark.runner import training_selection

    warnings.simplefilter("ignore")
    torch.set_num_threads(1)
    profiler = cProfile.Profile() if args.profile else None
    for env_name in args.envs.split(","):
        env = get_env(env_name)
        data = env.load()
        for method in args.methods.split(","):
            spec = get_method(method)

            def train(seed: int, max_steps: int | None = None) -> object:
                sel = training_selection(env, data, seed, label_mode=spec.selection)
                labels = training_labels(spec, sel.labels, data.task_ids[sel.indices])
                return spec(data.trajectories[sel.indices], labels, data.n_tasks, data.style_dim, seed, max_steps)

            train(seeds[0], 20)  # warm-up
            seconds = []
            for seed in seeds:
                if profiler is not None:
                    profiler.enable()
                started = time.process_time()
                model = train(seed)
                seconds.append(time.process_time() - started)
                if profiler is not None:
                    profiler.disable()
                info = model.info  # type: ignore[attr-defined]
                sha = weights_hash(model)
                recorded = BEFORE.get((env_name, method), (0.0, {}))[1].get(seed)
                print(json.dumps({"env": env_name, "method": method, "seed": seed, "cpu_s": round(seconds[-1], 3),
                                  "steps": info.steps, "restarts": len(info.restart_losses),
                                  "final_loss": info.final_loss, "sha": sha,
                                  "same_weights": None if recorded is None else sha == recorded}), flush=True)
            median = statistics.median(seconds)
            before = BEFORE.get((env_name, method))
            shown = f" (before {before[0]:.2f}: {before[0] / median:.2f}x)" if before else ""
            print(f"# {env_name} {method}: median {median:.2f} CPU s{shown}, load {os.getloadavg()[0]:.1f}", flush=True)
    if profiler is not None:
        profiler.dump_stats(args.profile)


if __name__ == "__main__":
    main()
