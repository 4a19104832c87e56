"""End-to-end PECAN training on the tiny synthetic two-task data set, checkpoints, determinism."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pecan import PecanConfig, PecanModel, train_pecan
from pecan.interface import StyleModel
from pecan.metrics import monotonicity, task_accuracy
from pecan.synthetic import make_toy_dataset, select_toy_training_set, toy_label_corners

FAST = dict(n_tasks=2, style_dim=2, n_restarts=1)


@pytest.fixture(scope="module")
def toy():
    return make_toy_dataset(n_per_axis=5, length=40)


@pytest.fixture(scope="module")
def trained(toy):
    idx, labels = select_toy_training_set(toy, seed=0)
    return train_pecan(toy.states[idx], labels, PecanConfig(**FAST), seed=0, label_corners=toy_label_corners(2))


def test_end_to_end_separates_tasks_and_orders_styles(toy, trained) -> None:
    assert isinstance(trained, StyleModel)
    assert task_accuracy(trained.encode_tasks(toy.states), toy.task_ids) == 1.0
    # measured on this 5x5 toy grid with the defaults (1 restart): 0.81-0.89 over seeds 0-7,
    # 0.85 for seed 0; with the pooled style input 0.62-0.92 (mean 0.81)
    assert monotonicity(trained.encode_styles(toy.states), toy.styles) > 0.75


def test_shapes_and_units_of_encode_and_decode(toy, trained) -> None:
    z = trained.encode_styles(toy.states)
    assert z.shape == (len(toy.states), 2) and np.all(np.abs(z) <= 1)
    out = trained.decode(np.zeros(2))
    assert out.shape == (2, 40, 2)
    assert trained.decode(np.zeros(2), task=1).shape == (40, 2)
    assert trained.decode(np.zeros((3, 2))).shape == (3, 2, 40, 2)
    # reconstructions come back in input units, close to the input
    recon = trained.reconstruct(toy.states)
    assert recon.shape == toy.states.shape
    assert np.mean((recon - toy.states) ** 2) < 0.1 * np.var(toy.states)


def test_save_load_round_trip(tmp_path, toy, trained) -> None:
    path = tmp_path / "m.pt"
    trained.save(path)
    loaded = PecanModel.load(path)
    np.testing.assert_array_equal(loaded.encode_styles(toy.states), trained.encode_styles(toy.states))
    np.testing.assert_array_equal(loaded.decode(np.array([0.3, -0.2])), trained.decode(np.array([0.3, -0.2])))
    assert loaded.config == trained.config and loaded.method == "pecan"


def test_same_seed_same_weights_other_seed_differs(toy) -> None:
    idx, labels = select_toy_training_set(toy, seed=1)
    cfg = PecanConfig(**{**FAST, "max_steps": 60})
    a = train_pecan(toy.states[idx], labels, cfg, seed=3)
    b = train_pecan(toy.states[idx], labels, cfg, seed=3)
    c = train_pecan(toy.states[idx], labels, cfg, seed=4)
    for k, v in a.net.state_dict().items():
        assert np.array_equal(v.numpy(), b.net.state_dict()[k].numpy()), k
    assert any(not np.array_equal(v.numpy(), c.net.state_dict()[k].numpy()) for k, v in a.net.state_dict().items())


def test_decode_all_tasks_matches_each_task_and_batches(trained) -> None:
    z = np.array([[0.2, -0.7], [-1.0, 1.0]])
    every = trained.decode(z)
    for k in range(2):
        np.testing.assert_allclose(every[:, k], trained.decode(z, task=k), atol=1e-5)
        np.testing.assert_allclose(every[1, k], trained.decode(z[1], task=k), atol=1e-5)


def test_progress_is_reported_and_ends_at_total(toy) -> None:
    idx, labels = select_toy_training_set(toy, seed=0)
    calls: list[tuple[int, int, float]] = []
    # (the style encoder sees pooled and standardised features: the toy's restarts then split
    # the demos otherwise than their groups after 50 steps, so the challenger path is exercised)
    cfg = PecanConfig(**{**FAST, "max_steps": 50, "n_restarts": 2, "style_normalization": "both"})
    model = train_pecan(toy.states[idx], labels, cfg, seed=0, progress=lambda *a: calls.append(a))
    assert calls[-1][0] == calls[-1][1] == 100
    assert all(np.isfinite(loss) for _, _, loss in calls)
    assert [c[0] for c in calls] == sorted(c[0] for c in calls)
    # after 50 steps neither restart splits the demos as their groups do: a challenger (restart
    # 10, not in the announced total) is trained too and wins here
    assert len(model.info.restart_losses) == 3 and model.info.final_loss == min(model.info.restart_losses)
    assert model.info.restart == 2 + cfg.collapse_restarts


def test_training_leaves_global_rng_and_threads_alone(toy) -> None:
    import torch

    idx, labels = select_toy_training_set(toy, seed=0)
    threads = torch.get_num_threads()
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    train_pecan(toy.states[idx], labels, PecanConfig(**{**FAST, "max_steps": 5}), seed=0)
    assert torch.equal(torch.rand(3), expected)
    assert torch.get_num_threads() == threads


def test_minibatch_training_is_deterministic_and_learns(toy) -> None:
    idx, labels = select_toy_training_set(toy, seed=2)
    cfg = PecanConfig(**{**FAST, "batch_size": 4, "max_steps": 40})
    a = train_pecan(toy.states[idx], labels, cfg, seed=1)
    b = train_pecan(toy.states[idx], labels, cfg, seed=1)
    np.testing.assert_array_equal(a.encode_styles(toy.states), b.encode_styles(toy.states))
    untrained = train_pecan(toy.states[idx], labels, cfg.replace(max_steps=1), seed=1)
    assert a.info.final_loss < 0.5 * untrained.info.final_loss


def test_collapse_restarts_train_more_only_while_a_latent_task_is_empty(toy) -> None:
    idx, labels = select_toy_training_set(toy, seed=0)
    cfg = PecanConfig(**FAST, max_steps=30)
    plain = train_pecan(toy.states[idx], labels, cfg.replace(collapse_restarts=0), seed=0,
                        label_corners=toy_label_corners(2))
    ruled = train_pecan(toy.states[idx], labels, cfg.replace(collapse_restarts=3), seed=0,
                        label_corners=toy_label_corners(2))
    assert len(np.unique(plain.encode_tasks(toy.states[idx]))) == 2  # no collapse: the same model
    assert len(ruled.info.restart_losses) == 1
    assert all(np.array_equal(a, b) for a, b in zip(plain.net.state_dict().values(), ruled.net.state_dict().values()))
    # identical demos can only ever fill one latent task: every extra restart is trained
    same = np.repeat(toy.states[idx][:1], 6, axis=0)
    with pytest.warns(UserWarning, match="k-means found no 2 groups"):
        merged = train_pecan(same, np.full(6, -1), cfg.replace(collapse_restarts=3, use_labels=False), seed=0)
    assert len(merged.info.restart_losses) == 1 + 3
    assert merged.info.final_loss == min(merged.info.restart_losses)


def test_collapse_restarts_must_be_a_non_negative_int() -> None:
    with pytest.raises(ValueError, match="collapse_restarts"):
        PecanConfig(n_tasks=2, style_dim=2, collapse_restarts=-1)


def test_start_task_encoder_at_puts_every_demo_in_its_group_and_touches_nothing_else() -> None:
    from pecan.checkpoint import build_net
    from pecan.network import init_linear_layers
    from pecan.training import start_task_encoder_at

    gen = torch.Generator().manual_seed(3)
    x = torch.randn(12, 20, generator=gen)
    groups = torch.tensor([2, 0, 1] * 4)
    net = build_net(PecanConfig(n_tasks=3, style_dim=2), 20, 4, None)
    init_linear_layers(net, gen)
    before = {k: v.clone() for k, v in net.state_dict().items()}
    assert not torch.equal(net.task_logits(x).argmax(-1), groups)
    start_task_encoder_at(net, x, groups, lr=3e-3)
    assert torch.equal(net.task_logits(x).argmax(-1), groups)
    changed = {k for k, v in net.state_dict().items() if not torch.equal(v, before[k])}
    assert changed and all(k.startswith("task_encoder.") for k in changed)
    assert all(p.grad is None for p in net.parameters())


def test_collapse_start_groups_starts_extra_restarts_at_the_task_groups(toy) -> None:
    """Extra restarts start their task encoder at the task groups, given or found by k-means
    (however close: the start is an initialisation the loss then judges); with
    collapse_start="random" they start at random."""
    from unittest import mock

    import pecan.training as training

    idx, labels = select_toy_training_set(toy, seed=0)
    demos, tasks = toy.states[idx], toy.task_ids[idx]
    seen: dict[str, object] = {}
    real = training.train_restarts

    def spy(*args, **kwargs):
        seen["build_extra"] = kwargs.get("build_extra")
        return real(*args, **kwargs)

    cfg = PecanConfig(**FAST, max_steps=2, collapse_restarts=1)
    with mock.patch.object(training, "train_restarts", spy):
        close = train_pecan(demos, labels, cfg, seed=0, label_corners=toy_label_corners(2))
        assert close.info.separation < 5 and seen["build_extra"] is not None  # k-means groups 3.7 apart
        x = torch.from_numpy(close.codec.features(demos))
        kmeans_groups = close.standardizer.assign(close.codec.features(demos))
        net = seen["build_extra"](torch.Generator().manual_seed(5))
        assert np.array_equal(net.task_logits(x).argmax(-1).numpy(), kmeans_groups)
        train_pecan(demos, labels, cfg, seed=0, label_corners=toy_label_corners(2), task_groups=tasks)
        net = seen["build_extra"](torch.Generator().manual_seed(5))
        assert np.array_equal(net.task_logits(x).argmax(-1).numpy(), tasks)
        train_pecan(demos, labels, cfg.replace(collapse_start="random"), seed=0,
                    label_corners=toy_label_corners(2), task_groups=tasks)
        assert seen["build_extra"] is None
    with pytest.raises(ValueError, match="collapse_start"):
        PecanConfig(n_tasks=2, style_dim=2, collapse_start="kmeans")


def test_same_partition_ignores_label_numbers() -> None:
    from pecan.clusters import same_partition

    assert same_partition([0, 0, 1, 2], [2, 2, 0, 1])
    assert not same_partition([0, 0, 1, 1], [0, 1, 1, 1])  # a set split or merged
    assert not same_partition([0, 0, 1, 1], [0, 0, 0, 0])
    with pytest.raises(ValueError, match="same length"):
        same_partition([0, 1], [0, 1, 1])


def test_group_challenger_replaces_a_winner_that_misplaces_demos(toy) -> None:
    """A chosen restart whose latent tasks do not split the demos as the task groups do faces one
    challenger, started at the groups with its task encoder held there while it trains; the lower
    loss wins. Here the first restart is made to misplace: its task encoder is fitted to put one
    demo of each task in the other's latent task, and it is not trained."""
    from unittest import mock

    import pecan.training as training
    from pecan.clusters import same_partition

    idx, labels = select_toy_training_set(toy, seed=0)
    demos, tasks = toy.states[idx], toy.task_ids[idx]
    wrong = tasks.copy()
    wrong[[np.flatnonzero(tasks == 0)[0], np.flatnonzero(tasks == 1)[0]]] = [1, 0]
    cfg = PecanConfig(**FAST, max_steps=60)
    x = torch.from_numpy(train_pecan(demos, labels, cfg.replace(max_steps=1), seed=0).codec.features(demos))
    real = training.train_restarts
    seen: dict[str, object] = {}

    def spy(seed, n_restarts, max_steps, build, fit, score, *args, **kwargs):
        challengers: dict[int, dict] = {}
        build_challenger = kwargs.get("build_challenger")
        seen["check_winner"] = kwargs.get("check_winner")

        def build_wrong(gen):
            return training.start_task_encoder_at(build(gen), x, torch.from_numpy(wrong), 3e-3)

        def build_marked(gen):
            net = build_challenger(gen)
            challengers[id(net)] = {k: v.clone() for k, v in net.task_encoder.state_dict().items()}
            return net

        def fit_challenger_only(net, gen, report):
            if id(net) not in challengers:
                return 0
            steps = fit(net, gen, report)
            held = all(torch.equal(v, challengers[id(net)][k]) for k, v in net.task_encoder.state_dict().items())
            seen["held"] = held
            return steps

        if build_challenger is not None:
            kwargs["build_challenger"] = build_marked
        kwargs["fit_together"] = None  # the first restarts through `fit` too (so they stay untrained)
        return real(seed, n_restarts, max_steps, build_wrong, fit_challenger_only, score, *args, **kwargs)

    with mock.patch.object(training, "train_restarts", spy):
        unchallenged = train_pecan(demos, labels, cfg.replace(group_challenger=False), seed=0,
                                   label_corners=toy_label_corners(2))
        assert seen["check_winner"] is None and len(unchallenged.info.restart_losses) == 1
        assert np.array_equal(unchallenged.encode_tasks(demos), wrong)
        challenged = train_pecan(demos, labels, cfg, seed=0, label_corners=toy_label_corners(2))
    assert seen["held"]  # the challenger's task encoder did not move while it trained
    assert len(challenged.info.restart_losses) == 2
    assert challenged.info.restart == cfg.n_restarts + cfg.collapse_restarts
    assert challenged.info.final_loss < unchallenged.info.final_loss
    assert same_partition(challenged.encode_tasks(demos), tasks)
    assert all(p.requires_grad for p in challenged.net.parameters())  # released after training
    # trained normally, the toy's winner splits the demos as their groups do: no challenger
    plain = train_pecan(demos, labels, cfg.replace(group_challenger=False), seed=0, label_corners=toy_label_corners(2))
    same = train_pecan(demos, labels, cfg, seed=0, label_corners=toy_label_corners(2))
    assert len(same.info.restart_losses) == 1
    assert all(torch.equal(a, b) for a, b in zip(plain.net.state_dict().values(), same.net.state_dict().values()))
    with pytest.raises(ValueError, match="group_challenger"):
        PecanConfig(n_tasks=2, style_dim=2, group_challenger=1)
