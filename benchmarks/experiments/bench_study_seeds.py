"""The driving study model over many model seeds: how often it meets the console's floors, and its encoder metrics.

    SDL_VIDEODRIVER=offscreen .venv/bin/python benchmarks/experiments/bench_study_seeds.py --seeds 0,1,2,3 \
        [--set measure_every=2]

For each model seed, trains one try of the driving study model with the code the study uses
(`study.models.training.train_driving_try`: the follow-up study's 24 demos, `driving_study_config`,
the driving measured-style term),
then prints one JSON line: the decoded quality of the study's 9 x 9 grid (agreement, out of range,
decoded monotonicity per task; `study.models.quality.decoded_quality`), whether it meets every
console floor (what makes `_train_driving` keep a seed), and the encoder's inconsistency and
monotonicity on all 352 driving trajectories (`pecan.metrics`, commanded styles). The study keeps
the first seed that meets the floors; this script shows the distribution that rule draws from
(docs/decisions.md, "The demo-transfer weight"). `--set NAME=VALUE` (repeatable)
overrides one `PecanConfig` setting by its flat name. ~25 s CPU per seed on one torch thread.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

from bench_env_setting import parse_setting


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2,3")
    parser.add_argument("--set", action="append", default=[], dest="settings",
                        help="one PecanConfig field, NAME=VALUE (repeatable)")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    import torch

    from pecan.metrics import inconsistency, monotonicity
    from study.benchmark.envs import DrivingProvider
    from study.models.quality import quality_summary
    from study.models.training import driving_training_set, train_driving_try

    torch.set_num_threads(1)
    overrides = dict(parse_setting(text) for text in args.settings)
    ds, sel, trajs, cfg, measure = driving_training_set()
    cfg = cfg.replace(**overrides)
    everything = DrivingProvider().load()  # the benchmark's view of the same 352 trajectories
    for seed in (int(s) for s in args.seeds.split(",")):
        cpu = time.process_time()
        model, _, quality = train_driving_try(ds, sel, trajs, cfg, measure, seed)
        codes = model.encode_styles(everything.trajectories)
        print(json.dumps({
            "seed": seed, "settings": overrides, "cpu_seconds": round(time.process_time() - cpu, 1),
            "agreement": quality.agreement, "out_of_range": quality.out_of_range,
            "decoded_monotonicity": [round(float(m), 4) for m in quality.monotonicity],
            "meets_floors": not quality_summary(quality)["warnings"],
            "inconsistency": inconsistency(codes, everything.commanded, everything.task_ids),
            "monotonicity": monotonicity(codes, everything.measured),
        }), flush=True)


if __name__ == "__main__":
    main()
