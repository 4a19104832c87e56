"""The baselines' settings per benchmark profile: PECAN's collapse restarts (`ours`), the
authors' SeGMA settings and Dupont's Joint VAE schedule (`paper`)."""

from __future__ import annotations

import numpy as np
import torch

from pecan.baselines.base import train_baseline
from pecan.baselines.segma import SegmaConfig, SegmaModel, train_segma
from pecan.methods import JOINTVAE_PAPER, OURS_BASELINE_HELP, SEGMA_PAPER, get_method


def _data(n: int = 8) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 12)[:, None]
    trajs = np.stack([np.hstack([t * (1 + k % 2 * 3), t * rng.uniform(0.5, 1.5)]) for k in range(n)])
    return trajs, np.arange(n) % 2


def _segma_restarts(cfg: SegmaConfig, tasks_of) -> list[float]:
    trajs, labels = _data()
    y = torch.as_tensor(labels)
    model = train_baseline(SegmaModel, "segma", trajs, cfg, 0,
                           lambda net, x, gen, step, rows: net.loss(x, y if rows is None else y[rows], cfg),
                           lambda net, x: net.loss(x, y, cfg), min_steps=1, latent_tasks=tasks_of)
    return model.info.restart_losses


def test_collapse_restarts_train_more_restarts_only_while_a_latent_task_stays_empty() -> None:
    cfg = SegmaConfig(2, 1, max_steps=5, min_steps=1, collapse_restarts=3)
    merged = lambda net, x: torch.zeros(len(x), dtype=torch.int64)  # noqa: E731  every demo in task 0
    split = lambda net, x: torch.arange(len(x)) % 2  # noqa: E731
    assert len(_segma_restarts(cfg, merged)) == 2 + 3
    assert len(_segma_restarts(cfg, split)) == 2
    assert len(_segma_restarts(SegmaConfig(2, 1, max_steps=5, min_steps=1), merged)) == 2  # default: off


def test_minibatch_epochs_are_seeded_and_differ_from_the_full_batch() -> None:
    trajs, labels = _data()
    full = SegmaConfig(2, 1, max_steps=4, min_steps=4, n_restarts=1)
    mini = SegmaConfig(2, 1, max_steps=4, min_steps=4, n_restarts=1, batch_size=3)
    a, b = train_segma(trajs, labels, mini, 1), train_segma(trajs, labels, mini, 1)
    c = train_segma(trajs, labels, full, 1)
    assert np.array_equal(a.encode_styles(trajs), b.encode_styles(trajs))
    assert not np.allclose(a.encode_styles(trajs), c.encode_styles(trajs))


def test_profiles_give_the_baselines_their_settings() -> None:
    trajs, labels = _data()
    ours = get_method("segma")(trajs, labels, 2, 1, seed=0, max_steps=3)
    paper = get_method("segma", "paper")(trajs, labels, 2, 1, seed=0, max_steps=3)
    assert ours.config.collapse_restarts == OURS_BASELINE_HELP["collapse_restarts"]
    assert (paper.config.hidden, paper.config.activation, paper.config.init, paper.config.batch_size) == (
        SEGMA_PAPER["hidden"], "tanh", "xavier", 9)
    assert paper.config.collapse_restarts == 0 and paper.config.n_restarts == 1
    vae = get_method("jointvae-high", "paper")(trajs, None, 2, 1, seed=0, max_steps=3)
    assert vae.config.lr == JOINTVAE_PAPER["lr"] and vae.config.n_restarts == 1 and vae.config.gamma == 30.0
    assert get_method("jointvae-low")(trajs, None, 2, 1, seed=0, max_steps=3).config.collapse_restarts == 8
