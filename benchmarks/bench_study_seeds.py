"""The driving study model over many model seeds: how often it meets the console's floors, and its encoder metrics.

    SDL_VIDEODRIVER=offscreen .venv/bin/python benchmarks/bench_study_seeds.py --seeds 0,1,2,3 \
        [--set measure_transfer_weight=3] [--set style_centre=labelled]

For each model seed, trains PECAN exactly as `study.models.training._train_driving` does for one
try (the follow-up study's 24 demos, `driving_study_config`, the driving measured-style term),
then prints one JSON line: the decoded quality of the study's 9 x 9 grid (agreement, out of range,
decoded monotonicity per task; `study.models.quality.decoded_quality`), whether it meets every
console floor (what makes `_train_driving` keep a seed), and the encoder's inconsistency and
monotonicity on all 352 driving trajectories (`pecan.metrics`, commanded styles). The study keeps
the first seed that meets the floors; this script shows the distribution that rule draws from
(docs/pecan.md, "The demo-transfer weight"). `--set NAME=VALUE` (repeatable) overrides one
`PecanConfig` field. ~25 s CPU per seed on one torch thread.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np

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
    from pecan.training import train_pecan
    from study.benchmark.envs import DrivingProvider
    from study.datasets.driving import LABEL_CORNERS, load_or_build_driving_dataset, select_training_set
    from study.engine.resources import LoadedModel
    from study.envs.driving import measure_style
    from study.envs.driving_style import driving_style_measure
    from study.models.config import DRIVING_SEED, N_RANDOM_PER_TASK, driving_study_config
    from study.models.latent_box import latent_box
    from study.models.quality import QUALITY_TOLERANCE, decoded_quality, quality_summary
    from study.models.task_map import task_index_from

    torch.set_num_threads(1)
    ds = load_or_build_driving_dataset()
    sel = select_training_set(ds, DRIVING_SEED, n_random_per_task=N_RANDOM_PER_TASK)
    trajs = np.asarray(ds.states)[sel.indices]
    demo_task_ids = np.asarray(ds.task_ids)[sel.indices]
    cfg = driving_study_config(len(ds.tasks))
    overrides = dict(parse_setting(text) for text in args.settings)
    cfg = cfg.replace(**overrides)
    measure = driving_style_measure([ds.tasks[t] for t in demo_task_ids], float(ds.dt), trajs.shape[1],
                                    QUALITY_TOLERANCE["driving"])
    everything = DrivingProvider().load()  # the benchmark's view of the same 352 trajectories
    for seed in (int(s) for s in args.seeds.split(",")):
        cpu = time.process_time()
        model = train_pecan(trajs, sel.labels, cfg, seed=seed, label_corners=LABEL_CORNERS, style_measure=measure)
        task_index = task_index_from(model, trajs, demo_task_ids, tuple(ds.tasks))
        low, high = latent_box(model, trajs, sel.labels)
        quality = decoded_quality(LoadedModel(model, task_index, np.asarray(low), np.asarray(high)), tuple(ds.tasks),
                                  lambda states, task: measure_style(states, task, float(ds.dt)),
                                  (40.0, 10.0), (100.0, 30.0), "driving")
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
