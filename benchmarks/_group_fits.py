"""Shared by the diag_group_* scripts: each benchmark job run up to where `train_pecan` fits its
task groups, then stopped (no training), with what an inspection of the groups needs."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np

FAMILY = ("pecan", "pecan-paper", "ours-l", "ours-x")  # the methods that train with task groups


class _Stop(Exception):
    """Raised in place of training once the groups are inspected."""


def reference_config(ref: str) -> Any:
    """The `BenchmarkConfig` that made `results/<ref>.csv` (its sidecar's "config")."""
    from study.benchmark.runner import BenchmarkConfig

    cfg = json.loads(Path(f"results/{ref}.json").read_text())["config"]
    return BenchmarkConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in cfg.items()})


def group_fits(ref: str, inspect: Callable[..., Any]) -> Iterator[tuple[Any, Any]]:
    """(job, inspect's result) for every PECAN-family job of reference `ref`; the result is None
    for a job that fits no task groups. inspect(fit, feats, everything, demo_tasks): `fit(space)`
    fits the job's groups as `train_pecan` would, in "states" or "features"
    (`ClusterStandardizer.fit`); `feats` the training demos' codec features, `everything` those
    of the env's whole trajectory set, `demo_tasks` each demo's true task."""
    import pecan.training as training
    from pecan.clusters import ClusterStandardizer
    from study.benchmark.envs import get_env
    from study.benchmark.runner import plan, run_job

    real_fit, real_codec_fit = ClusterStandardizer.fit, training.TrajectoryCodec.fit
    cfg = reference_config(ref)
    provider = get_env(cfg.env)
    data = provider.load()
    task_ids = np.asarray(data.task_ids)
    state: dict[str, Any] = {}

    def codec_fit(*args, **kwargs):
        state["codec"] = real_codec_fit(*args, **kwargs)
        return state["codec"]

    def stop_at_fit(feats, k, std, seed, groups=None, space="states"):
        everything = state["codec"].features(data.trajectories)
        demo_rows = ((feats[:, None, :] - everything[None]) ** 2).sum(-1).argmin(1)  # each demo in Ξ
        state["out"] = inspect(lambda s: real_fit(feats, k, std, seed, groups, space=s), feats, everything,
                               task_ids[demo_rows])
        raise _Stop

    with mock.patch.object(training.ClusterStandardizer, "fit", staticmethod(stop_at_fit)), \
            mock.patch.object(training.TrajectoryCodec, "fit", staticmethod(codec_fit)):
        for job in plan(cfg):
            if job.method not in FAMILY:
                continue
            state.pop("out", None)
            try:
                run_job(provider, job)
            except _Stop:
                pass
            yield job, state.get("out")
