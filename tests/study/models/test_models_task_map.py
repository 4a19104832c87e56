"""Which latent task is which environment task (`study.models.task_map`), and the preparation's
rule that a model separates the tasks only when every demo sits in its own task's latent task."""

from __future__ import annotations

import numpy as np

from study.models.task_map import misplaced_demos, task_index_from
from study.models.training import _train_separating

TASKS = ("a", "b", "c")
TASK_IDS = np.array([0, 0, 0, 1, 1, 1, 2, 2])
# demo of task t: two states at t (so the decoder of latent task k reconstructs task k best)
TRAJS = np.repeat(TASK_IDS.astype(float)[:, None, None], 2, axis=1)


class StubModel:
    """A trained model's interface: fixed latent tasks; latent task k decodes to states k."""

    n_tasks = 3

    def __init__(self, latent: list[int]) -> None:
        self.latent = np.asarray(latent)

    def encode_tasks(self, trajectories: np.ndarray) -> np.ndarray:
        return self.latent

    def encode_styles(self, trajectories: np.ndarray) -> np.ndarray:
        return np.zeros((len(trajectories), 1))

    def decode(self, z: np.ndarray, task: int) -> np.ndarray:
        return np.full((2, 1), float(task))


# robot P01, seed 0: the vote maps a -> 2, b -> 0, c -> 1 (a 1-1 tie broken towards latent 1),
# but one of c's two demos sits in a's latent task 2
P01_SEED0 = [2, 2, 2, 0, 0, 0, 2, 1]
SEPARATED = [0, 0, 0, 1, 1, 1, 2, 2]


def test_a_majority_vote_can_hide_a_misplaced_demo() -> None:
    model = StubModel(P01_SEED0)
    index = task_index_from(model, TRAJS, TASK_IDS, TASKS)
    assert index == {"a": 2, "b": 0, "c": 1}
    assert misplaced_demos(model, TRAJS, TASK_IDS, index, TASKS) == 1
    good = StubModel(SEPARATED)
    assert misplaced_demos(good, TRAJS, TASK_IDS, task_index_from(good, TRAJS, TASK_IDS, TASKS), TASKS) == 0


def test_preparation_moves_on_to_the_next_seed_when_a_demo_is_misplaced() -> None:
    models = {0: StubModel(P01_SEED0), 1: StubModel(SEPARATED)}
    model, index, seed, err = _train_separating(lambda s: models[s], TRAJS, TASK_IDS, TASKS, seed=0, tries=4)
    assert seed == 1 and model is models[1]
    assert index == {"a": 0, "b": 1, "c": 2} and err == 0.0


def test_without_a_separating_seed_the_best_decoder_map_is_kept() -> None:
    # seed 0 merges b and c into latent 1 (the vote raises), seed 1 misplaces one demo
    models = {0: StubModel([0, 0, 0, 1, 1, 1, 1, 1]), 1: StubModel(P01_SEED0)}
    model, index, seed, err = _train_separating(lambda s: models[s], TRAJS, TASK_IDS, TASKS, seed=0, tries=2)
    # both decode every task perfectly through the decoder map, so the first (seed 0) is kept
    assert seed == 0 and err == 0.0 and sorted(index.values()) == [0, 1, 2]
