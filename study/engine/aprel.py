"""APReL inside a session: the belief per target, rebuilt deterministically from recorded answers.

The belief of a target is `SamplingBelief(dim, rng=default_rng(SeedSequence([seed, crc32(method),
kind, index])))` updated with the target's answers in order; the query shown is `select_query` on
that belief (excluding pairs already asked). Replaying the answers after a restart therefore gives
the same belief and the same next query as the live session had.
"""

from __future__ import annotations

import zlib
from typing import Any, Sequence

import numpy as np

from aprel_baseline import SamplingBelief, select_query
from db.values import Attempt
from study.engine.resources import DrivingResources
from study.engine.steps import Query


class AprelState:
    """Cached beliefs and pending queries of one session's APReL targets."""

    def __init__(self, res: DrivingResources, settings: Any, seed: int) -> None:
        self._belief_cls, self._select = SamplingBelief, select_query
        self.res, self.settings, self.seed = res, settings, int(seed)
        self.pool = res.pools[settings.query_task]
        self.features = np.asarray(self.pool.features, dtype=np.float64)
        self._beliefs: dict[int, tuple[int, Any]] = {}
        self._queries: dict[tuple[int, int], tuple[int, int]] = {}

    def _seed(self, key: tuple[str, str, int], extra: int = 0) -> np.random.SeedSequence:
        method, kind, index = key
        return np.random.SeedSequence([self.seed & 0xFFFFFFFF, zlib.crc32(method.encode()), {"test": 0, "practice": 1}[kind], index, extra])

    def belief(self, target_id: int, key: tuple[str, str, int], answers: Sequence[Attempt]) -> Any:
        """The belief after `answers` (cached; rebuilt by replay when the count differs)."""
        cached = self._beliefs.get(target_id)
        if cached is not None and cached[0] == len(answers):
            return cached[1]
        belief = self._belief_cls(self.features.shape[1], rng=np.random.default_rng(self._seed(key)))
        for a in answers:
            belief.update(self.features[a.query[0]], self.features[a.query[1]], int(a.choice))
        self._beliefs[target_id] = (len(answers), belief)
        return belief

    def query(self, target_id: int, key: tuple[str, str, int], answers: Sequence[Attempt]) -> Query:
        """The next pair (pool indices) of the current target and the trajectories to show."""
        n = len(answers)
        pair = self._queries.get((target_id, n))
        if pair is None:
            belief = self.belief(target_id, key, answers)
            asked = [(a.query[0], a.query[1]) for a in answers]
            rng = np.random.default_rng(self._seed(key, n + 1)) if self.settings.acquisition == "random" else None
            pair = self._select(belief, self.features, acquisition=self.settings.acquisition, exclude=asked, rng=rng)
            self._queries[(target_id, n)] = pair
        a, b = int(pair[0]), int(pair[1])
        ia, ib = int(self.pool.indices[a]), int(self.pool.indices[b])
        styles = np.asarray(self.pool.styles, dtype=np.float64)
        return Query(
            target_id, a, b, self.settings.query_task, self.res.dataset_states[ia], self.res.dataset_states[ib],
            (float(styles[a][0]), float(styles[a][1])), (float(styles[b][0]), float(styles[b][1])),
        )

    def learned_after(
        self, target_id: int, key: tuple[str, str, int], answers: Sequence[Attempt], pair: tuple[int, int], choice: int
    ) -> dict[str, int]:
        """Update the belief with one more answer; the learned behaviour per task (data set index)."""
        belief = self.belief(target_id, key, answers)
        belief.update(self.features[pair[0]], self.features[pair[1]], int(choice))
        self._beliefs[target_id] = (len(answers) + 1, belief)
        learned = self.res.learned_behaviour(belief, self.res.pools)
        return {task: int(i) for task, i in learned.items()}
