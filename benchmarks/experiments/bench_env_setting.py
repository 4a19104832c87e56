"""Does an env need its own PECAN setting? The default against one `PecanConfig` override (issue #15).

    SDL_VIDEODRIVER=offscreen .venv/bin/python benchmarks/experiments/bench_env_setting.py \
        --env platforms --set recon_scale=pooled --seeds 100,101,102,103,104

For each training-set seed (use seeds the benchmark does not report on: its runs use 0-19), draws
the benchmark's training selection for the env, trains PECAN with the library default and with the
override (the same seed, one torch thread), scores both with the benchmark's `evaluate` (encoder
and decoded metrics on the env's full trajectory set), and prints one JSON line per model, then the
means of each metric for both settings and the paired differences. docs/platforms.md records the
platforms check this script makes (`recon_scale=pooled`, seeds 100-104). `--method ours-l` trains
the Ours-L ablation (no labels) with and without the override instead of PECAN; `--method
pecan-measured` trains PECAN with the env's differentiable style measure (`pecan.measured`), as the
benchmark's `pecan-measured` and the study models do. `--set ''` trains
the default alone: run it from two checkouts (`PYTHONPATH=<worktree>`) to compare a change of the
code on the same seeds (docs/decisions.md, "Still dimensions in the reconstruction scale").
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np


def parse_setting(text: str) -> tuple[str, object]:
    """'name=value' -> (name, value): value as int, float, true/false or the plain string."""
    if "=" not in text:
        raise SystemExit(f"--set needs NAME=VALUE; got {text!r}")
    name, raw = text.split("=", 1)
    for cast in (int, float):
        try:
            return name, cast(raw)
        except ValueError:
            pass
    return name, {"true": True, "false": False}.get(raw.lower(), raw)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    # defaults: the platforms check of docs/platforms.md (what `make bench` runs, with its 5 seeds)
    parser.add_argument("--env", default="platforms")
    parser.add_argument("--set", default="recon_scale=pooled", dest="setting",
                        help="one PecanConfig field, NAME=VALUE (default recon_scale=pooled); '' = the "
                             "default alone (to compare two checkouts of the code on the same seeds)")
    parser.add_argument("--seeds", default="100,101,102,103,104")
    parser.add_argument("--max-steps", type=int, default=None, help="cap the steps (smoke tests only)")
    parser.add_argument("--method", choices=("pecan", "pecan-measured", "ours-l"), default="pecan")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    import torch

    from pecan import PecanConfig
    from pecan.ablations import train_ours_l
    from pecan.training import train_pecan
    from study.benchmark.envs import get_env
    from study.benchmark.evaluate import evaluate
    from study.benchmark.runner import training_selection

    torch.set_num_threads(1)
    env = get_env(args.env)
    if args.method == "pecan-measured" and not hasattr(env, "style_measure"):
        raise SystemExit(f"env {env.name!r} has no differentiable style measure (needed by pecan-measured)")
    data = env.load()
    base = PecanConfig(n_tasks=data.n_tasks, style_dim=data.style_dim)
    if args.max_steps:
        base = base.replace(max_steps=args.max_steps)
    variants = {"default": base}
    if args.setting:
        name, value = parse_setting(args.setting)
        variants[f"{name}={value}"] = base.replace(**{name: value})
    rows: dict[str, list[dict[str, float]]] = {v: [] for v in variants}
    for seed in (int(s) for s in args.seeds.split(",")):
        sel = training_selection(env, data, seed)
        for label, cfg in variants.items():
            cpu = time.process_time()
            demos = data.trajectories[sel.indices]
            if args.method == "ours-l":
                model = train_ours_l(demos, None, cfg, seed)
            else:
                measure = env.style_measure(data, sel) if args.method == "pecan-measured" else None
                model = train_pecan(demos, sel.labels, cfg, seed, label_corners=data.label_corners,
                                    style_measure=measure)
            metrics = {m: float(v) for m, v in evaluate(model, data, env, sel).items()}
            rows[label].append(metrics)
            print(json.dumps({"env": env.name, "method": args.method, "setting": label, "seed": seed,
                              "cpu_seconds": round(time.process_time() - cpu, 1), **metrics}), flush=True)
    names = list(rows["default"][0])
    if len(variants) == 1:
        print(f"\nmeans over {len(rows['default'])} seeds: metric, default")
        for m in names:
            print(f"  {m:22s} {np.nanmean([r[m] for r in rows['default']]):9.4f}")
        return
    other = list(variants)[1]
    print(f"\nmeans over {len(rows['default'])} seeds: metric, default, {other}, mean paired difference")
    for m in names:
        a = np.array([r[m] for r in rows["default"]])
        b = np.array([r[m] for r in rows[other]])
        print(f"  {m:22s} {np.nanmean(a):9.4f} {np.nanmean(b):9.4f} {np.nanmean(b - a):+9.4f}")


if __name__ == "__main__":
    main()
