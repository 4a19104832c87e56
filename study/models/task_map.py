"""Which latent task is which environment task: latent task ids are arbitrary, so the map
environment task -> latent id is computed at training time and stored with the model."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np


def task_index_from(model: Any, trajectories: np.ndarray, task_ids: np.ndarray, tasks: tuple[str, ...]) -> dict[str, int]:
    """Map each environment task to the latent task most of its demos encode to (majority vote).

    ValueError when two tasks share a latent task (the task encoder did not separate the tasks).
    """
    latent = np.asarray(model.encode_tasks(trajectories))
    out = {}
    for k, task in enumerate(tasks):
        mine = latent[np.asarray(task_ids) == k]
        out[task] = int(np.bincount(mine, minlength=model.n_tasks).argmax())
    if len(set(out.values())) != len(tasks):
        raise ValueError(f"the model maps several tasks to one latent task: {out}")
    return out


def misplaced_demos(model: Any, trajectories: np.ndarray, task_ids: np.ndarray, index: dict[str, int],
                    tasks: tuple[str, ...]) -> int:
    """How many demos the task encoder puts in another latent task than their task's (`index`,
    e.g. from `task_index_from`). A majority vote can map every task to its own latent task while
    a demo still sits in another task's (robot P01, seed 0: one of task 2's two demos in task 0's
    latent task, a tie the vote broke; that model's slider agreed at 0.41)."""
    latent = np.asarray(model.encode_tasks(trajectories))
    wanted = np.array([index[tasks[t]] for t in np.asarray(task_ids)])
    return int(np.sum(latent != wanted))


def decoder_task_index(model: Any, trajectories: np.ndarray, task_ids: np.ndarray, tasks: tuple[str, ...]) -> tuple[dict[str, int], float]:
    """The one-to-one map task -> latent task whose decoder best reconstructs that task's demos
    from their own style codes, and its mean squared error (what a participant would see)."""
    z = np.asarray(model.encode_styles(trajectories))
    n = len(tasks)
    cost = np.zeros((n, model.n_tasks))
    for t in range(n):
        idx = np.flatnonzero(np.asarray(task_ids) == t)
        for k in range(model.n_tasks):
            cost[t, k] = np.mean([np.mean((np.asarray(model.decode(z[i], task=k)) - trajectories[i]) ** 2) for i in idx])
    best = min(itertools.permutations(range(model.n_tasks), n), key=lambda p: sum(cost[t, p[t]] for t in range(n)))
    return {task: int(best[t]) for t, task in enumerate(tasks)}, float(np.mean([cost[t, best[t]] for t in range(n)]))
