"""`pecan.batched`: restarts trained side by side with hand-written gradients (issue 35 item 3).

The gradients are checked against autograd on `pecan.training`'s own loss (float64, so the two
orders of summation agree to ~1e-15), and side-by-side training against the per-restart loop
(float32 on this CPU: the same draws and objective, so the losses agree to rounding early on).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import pecan.training as training
from pecan import PecanConfig, train_pecan
from pecan.batched import FullBatchObjective, StackedPecan, fit_side_by_side, supports
from pecan.network import PecanNet, init_classifier, init_linear_layers
from pecan.stack import PlateauSchedule
from pecan.training import _full_batch_terms, _group_pairs, _loss_terms

N, F, T, D, M = 16, 12, 2, 2, 4


def _nets(activation: str, dtype: torch.dtype, n: int = 2, style_width: int = F + 3) -> list[PecanNet]:
    nets = []
    for r in range(n):
        net = PecanNet(F, T, D, M, (8, 5), (5, 8), activation, n_style_inputs=style_width)
        gen = torch.Generator().manual_seed(r)
        init_linear_layers(net, gen)
        init_classifier(net.classifier, "random", gen)
        nets.append(net.to(dtype))
    return nets


def _data(dtype: torch.dtype) -> dict:
    gen = torch.Generator().manual_seed(7)
    return {
        "x": torch.randn(N, F, generator=gen, dtype=dtype),
        "x_style": torch.randn(N, F + 3, generator=gen, dtype=dtype),
        "labels": torch.tensor([0, 1, 2, 3, -1, -1, 0, 1, 2, 3, -1, -1, -1, 2, 1, 0]),
        "weights": torch.rand(N, F, generator=gen, dtype=dtype) + 0.5,
        "pairs": _group_pairs(np.array([0] * 8 + [1] * 8), N),
    }


@pytest.mark.parametrize("activation", ["relu", "tanh"])
@pytest.mark.parametrize("interp", [1.0, 0.0])
@pytest.mark.parametrize("temperature", [1.0, 0.5])
@pytest.mark.parametrize("weighted", [True, False])
@pytest.mark.parametrize("use_labels", [True, False])
def test_hand_written_gradients_are_autograds_of_the_training_loss(activation, interp, temperature, weighted,
                                                                  use_labels):
    dtype = torch.float64
    cfg = PecanConfig(n_tasks=T, style_dim=D, activation=activation, interp_weight=interp, recon_weight=1.3,
                      ce_weight=0.7, gumbel_temperature=temperature, use_labels=use_labels, interp_samples=9)
    data = _data(dtype)
    weights = data["weights"] if weighted else None
    nets = _nets(activation, dtype)
    gens = [torch.Generator().manual_seed(100 + r) for r in range(2)]
    states = [g.get_state() for g in gens]
    objective = FullBatchObjective(data["x"], data["x_style"], data["labels"], weights, data["pairs"], M,
                                   cfg.recon_weight, cfg.ce_weight, cfg.interp_weight, cfg.interp_samples,
                                   temperature, use_labels)
    stacked = StackedPecan(nets)
    losses = objective(stacked, gens)
    lab = torch.nonzero(data["labels"] >= 0).flatten()
    for r, net in enumerate(nets):
        gen = torch.Generator()
        gen.set_state(states[r])  # the same draws as the side-by-side step took
        if interp:
            recon, ce, mix = _full_batch_terms(net, data["x"], data["x_style"], lab, data["labels"][lab], cfg, gen,
                                               weights, data["pairs"], {})
            loss = cfg.recon_weight * recon + cfg.ce_weight * ce + cfg.interp_weight * mix
        else:
            recon, ce = _loss_terms(net, data["x"], data["x_style"], lab, data["labels"][lab], cfg, gen, weights)
            loss = cfg.recon_weight * recon + cfg.ce_weight * ce
        assert float(losses[r]) == pytest.approx(float(loss.detach()), rel=1e-12)
        params = [*net.task_encoder.parameters(), *net.style_encoder.parameters(), *net.decoder.parameters(),
                  *net.classifier.parameters()]
        expected = torch.autograd.grad(loss, params, allow_unused=True)
        _, mine = stacked.restart_params(r)
        assert len(mine) == len(expected)
        for param, want, got in zip(params, expected, mine):  # stacked weights are (in, out), biases (1, out)
            want = torch.zeros_like(param) if want is None else want
            got = got.t() if param.dim() == 2 else got.reshape(param.shape)
            assert torch.allclose(got, want, rtol=1e-10, atol=1e-13)


def test_the_gradient_of_a_wrong_loss_would_be_caught():
    """The check above can fail: a gradient of the reconstruction without its weights differs."""
    dtype = torch.float64
    data = _data(dtype)
    nets = _nets("relu", dtype)
    args = (data["x"], data["x_style"], data["labels"])
    with_w = FullBatchObjective(*args, data["weights"], None, M, 1.0, 1.0, 0.0, 4, 1.0, True)
    without = FullBatchObjective(*args, None, None, M, 1.0, 1.0, 0.0, 4, 1.0, True)
    a, b = StackedPecan(nets), StackedPecan(nets)
    with_w(a, [torch.Generator().manual_seed(1) for _ in range(2)])
    without(b, [torch.Generator().manual_seed(1) for _ in range(2)])
    assert not torch.allclose(a.decoder.weight_grads[-1], b.decoder.weight_grads[-1])


def _toy(n_per_task: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Two tasks of straight 2-D paths whose slopes and speeds are the two style dimensions."""
    rng = np.random.default_rng(3)
    t = np.linspace(0, 1, 20)[:, None]
    demos, labels = [], []
    for task in range(2):
        for k in range(n_per_task):
            a, b = rng.uniform(-1, 1, 2)
            start = np.array([3.0 * task, 0.0])
            demos.append(start + t * np.array([1 + 0.5 * a, 0.5 * b]) + 0.01 * rng.standard_normal((20, 2)))
            labels.append(int(a > 0) * 2 + int(b > 0) if k < 4 else -1)
    return np.stack(demos), np.array(labels)


def test_side_by_side_training_follows_the_per_restart_loop(monkeypatch):
    demos, labels = _toy()
    cfg = PecanConfig(n_tasks=2, style_dim=2, max_steps=40)
    fast = train_pecan(demos, labels, cfg, seed=3)
    monkeypatch.setattr(training, "SIDE_BY_SIDE", False)
    slow = train_pecan(demos, labels, cfg, seed=3)
    assert fast.info.steps == slow.info.steps and fast.info.restart == slow.info.restart
    assert len(fast.info.restart_losses) == len(slow.info.restart_losses)
    assert np.allclose(fast.info.restart_losses, slow.info.restart_losses, rtol=1e-3)
    for (name, a), b in zip(fast.net.state_dict().items(), slow.net.state_dict().values()):
        assert torch.allclose(a, b, rtol=1e-3, atol=1e-5), name


def test_progress_runs_up_to_the_announced_total():
    demos, labels = _toy()
    cfg = PecanConfig(n_tasks=2, style_dim=2, max_steps=400)
    calls: list[tuple[int, int]] = []
    train_pecan(demos, labels, cfg, seed=0, progress=lambda step, total, loss: calls.append((step, total)))
    steps = [s for s, _ in calls]
    assert steps == sorted(steps) and calls[-1] == (800, 800) and len(calls) > 10


def test_a_diverged_restart_is_frozen_while_the_other_trains():
    data = _data(torch.float32)
    nets = _nets("relu", torch.float32)
    with torch.no_grad():
        nets[0].decoder[0].weight.fill_(math.nan)
    objective = FullBatchObjective(data["x"], data["x_style"], data["labels"], None, data["pairs"], M,
                                   1.0, 1.0, 1.0, 8, 1.0, True)
    schedule = PlateauSchedule(lr=3e-3, max_steps=30, patience=100, lr_decay=0.5, max_lr_drops=3)
    before = {k: v.clone() for k, v in nets[1].state_dict().items()}
    reported: list[float] = []
    steps = fit_side_by_side(nets, [torch.Generator().manual_seed(r) for r in range(2)], objective, schedule,
                             reported.append)
    assert steps == [1, 30]
    assert len(reported) == 30 and all(math.isfinite(v) for v in reported)
    assert any(not torch.equal(v, before[k]) for k, v in nets[1].state_dict().items())


def test_each_restart_stops_at_its_own_plateau():
    """Both restarts end by their plateau rule, long before max_steps."""
    data = _data(torch.float32)
    nets = _nets("relu", torch.float32)
    objective = FullBatchObjective(data["x"], data["x_style"], data["labels"], None, data["pairs"], M,
                                   1.0, 1.0, 1.0, 8, 1.0, True)
    schedule = PlateauSchedule(lr=3e-3, max_steps=3000, patience=5, lr_decay=0.5, max_lr_drops=1, rel_tol=0.02)
    steps = fit_side_by_side(nets, [torch.Generator().manual_seed(r) for r in range(2)], objective, schedule)
    assert all(1 < s < 3000 for s in steps)


def test_each_restart_steps_at_its_own_learning_rate():
    """Once the rates differ, Adam updates each restart with its own: a rate of 0 leaves restart 1
    where it was while restart 0 moves; a restart that is not running is not touched either."""
    from pecan.batched import _SideBySideAdam

    model = StackedPecan(_nets("relu", torch.float32))
    for g in (g for part in model.parts for g in part.grads()):
        g.fill_(0.5)
    adam = _SideBySideAdam(model, lr=1e-2)
    before = [p.clone() for p in adam.params]
    adam.lrs = [1e-2, 0.0]
    adam.step([0, 1])
    assert all(not torch.equal(p[0], b[0]) and torch.equal(p[1], b[1]) for p, b in zip(adam.params, before))
    moved = [p.clone() for p in adam.params]
    adam.lrs = [1e-2, 1e-2]
    adam.step([1])  # restart 0 stopped
    assert all(torch.equal(p[0], m[0]) and not torch.equal(p[1], m[1]) for p, m in zip(adam.params, moved))


def test_layouts_it_does_not_differentiate_go_through_autograd():
    assert supports(_nets("relu", torch.float32)[0])
    assert not supports(_nets("elu", torch.float32)[0])
    demos, labels = _toy()
    for cfg in (PecanConfig(n_tasks=2, style_dim=2, max_steps=20, activation="elu"),
                PecanConfig(n_tasks=2, style_dim=2, max_steps=20, encoder_input="whitened",
                            style_normalization="pooled"),
                PecanConfig(n_tasks=2, style_dim=2, max_steps=20, batch_size=4)):
        model = train_pecan(demos, labels, cfg, seed=0)
        assert math.isfinite(model.info.final_loss)


def test_a_held_task_encoder_stays_where_it_started():
    data = _data(torch.float32)
    nets = _nets("relu", torch.float32, n=1)
    objective = FullBatchObjective(data["x"], data["x_style"], data["labels"], None, data["pairs"], M,
                                   1.0, 1.0, 1.0, 8, 1.0, True)
    schedule = PlateauSchedule(lr=3e-3, max_steps=20, patience=100, lr_decay=0.5, max_lr_drops=3)
    task_before = {k: v.clone() for k, v in nets[0].task_encoder.state_dict().items()}
    style_before = {k: v.clone() for k, v in nets[0].style_encoder.state_dict().items()}
    fit_side_by_side(nets, [torch.Generator().manual_seed(0)], objective, schedule, train_task=False)
    assert all(torch.equal(v, task_before[k]) for k, v in nets[0].task_encoder.state_dict().items())
    assert not all(torch.equal(v, style_before[k]) for k, v in nets[0].style_encoder.state_dict().items())
