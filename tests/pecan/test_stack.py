"""The shared stack: one seeding scheme, the plateau loop, the restart driver, the label check."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from pecan.stack import (
    LeanAdam, PlateauSchedule, check_label_values, descend, plateau_descent, restart_generators, train_restarts,
)


def _scripted(losses: list[float]):
    """An epoch function replaying `losses`, recording the learning rate it saw each epoch."""
    seen: list[float] = []

    def epoch(step: int, opt: torch.optim.Optimizer) -> float:
        seen.append(opt.param_groups[0]["lr"])
        return losses[step - 1]

    return epoch, seen


def test_restart_generators_follow_the_seed_and_a_prefix_does_not_depend_on_the_count() -> None:
    a = [g.initial_seed() for g in restart_generators(7, 3)]
    assert a == [g.initial_seed() for g in restart_generators(7, 3)] and len(set(a)) == 3
    assert [g.initial_seed() for g in restart_generators(7, 1)] == a[:1]
    assert a != [g.initial_seed() for g in restart_generators(8, 3)]
    with pytest.raises(ValueError, match="non-negative int"):
        restart_generators(-1, 2)


def test_lean_adam_gives_torch_fused_adams_numbers_bit_for_bit() -> None:
    """Same updates as torch.optim.Adam(fused=True): sizes off the vector width, gradients of very
    different scales, a parameter left without a gradient in some steps, a cut learning rate."""
    gen = torch.Generator().manual_seed(0)
    shapes = [(64, 120), (64,), (2, 16), (2,), (4, 2), (4,), (120,), (3, 5), (1,)]
    ref = [torch.nn.Parameter(torch.randn(s, generator=gen)) for s in shapes]
    ours = [torch.nn.Parameter(p.detach().clone()) for p in ref]
    torch_opt, lean = torch.optim.Adam(ref, lr=3e-3, fused=True), LeanAdam(ours, 3e-3)
    for step in range(120):
        for opt, params in ((torch_opt, ref), (lean, ours)):
            opt.zero_grad(set_to_none=True)
        for k, shape in enumerate(shapes):
            if k == 3 and step % 7 == 3:  # no gradient this step
                continue
            scale = 10.0 ** float(torch.randint(-8, 3, (1,), generator=gen))
            grad = torch.randn(shape, generator=gen) * scale
            ref[k].grad, ours[k].grad = grad.clone(), grad.clone()
        if step == 60:
            for opt in (torch_opt, lean):
                opt.param_groups[0]["lr"] *= 0.3
        torch_opt.step()
        lean.step()
    for a, b in zip(ref, ours):
        assert torch.equal(a, b)
    assert torch.equal(torch.stack([torch_opt.state[p]["step"] for p in ref]), lean._counts)


def test_descend_on_lean_adam_takes_the_same_steps_as_backward() -> None:
    """`descend` hands LeanAdam the gradients of `torch.autograd.grad`; the parameters must move
    exactly as with `loss.backward()` and `.grad`, also with a frozen and an unused parameter."""
    def build() -> tuple[torch.nn.Module, list[torch.nn.Parameter]]:
        torch.manual_seed(0)
        net = torch.nn.Sequential(torch.nn.Linear(5, 8), torch.nn.ReLU(), torch.nn.Linear(8, 2))
        extra = [torch.nn.Parameter(torch.ones(3)), torch.nn.Parameter(torch.ones(2), requires_grad=False)]
        return net, [*net.parameters(), *extra]

    x = torch.randn(7, 5, generator=torch.Generator().manual_seed(1))
    (net_a, params_a), (net_b, params_b) = build(), build()
    opt_a, opt_b = LeanAdam(params_a, 1e-2), LeanAdam(params_b, 1e-2)
    for _ in range(25):
        descend(opt_a, (net_a(x) ** 2).mean())  # extra[0] is unused, extra[1] frozen
        opt_b.zero_grad()
        (net_b(x) ** 2).mean().backward()
        opt_b.step()
    for a, b in zip(params_a, params_b):
        assert torch.equal(a, b)
    assert all(p.grad is None for p in params_a)


def test_the_plateau_cuts_the_rate_then_stops() -> None:
    param = [torch.nn.Parameter(torch.zeros(1))]
    sched = PlateauSchedule(lr=1.0, max_steps=50, patience=2, lr_decay=0.5, max_lr_drops=1, rel_tol=0.1)
    # improves at 1 (from inf) and 2 (by more than 10 %), not at 3-4 (cut), not at 5-6 (stop)
    epoch, seen = _scripted([10.0, 5.0, 4.9, 4.8, 4.7, 4.6] + [0.0] * 44)
    assert plateau_descent(param, sched, epoch) == 6
    assert seen == [1.0] * 4 + [0.5] * 2


def test_windows_an_absolute_tolerance_and_a_minimum_number_of_steps() -> None:
    param = [torch.nn.Parameter(torch.zeros(1))]
    flat = [-3.0] * 40  # negative losses (log terms): never improves after the first window
    sched = PlateauSchedule(lr=1.0, max_steps=40, patience=1, lr_decay=0.5, max_lr_drops=0, abs_tol=0.1,
                            window=4, min_steps=20)
    epoch, _ = _scripted(flat)
    assert plateau_descent(param, sched, epoch) == 20  # the second window is stale, but not before 20
    assert PlateauSchedule(1.0, 1, 1, 0.5, 0, rel_tol=0.1).improves(-3.4, -3.0)
    assert not PlateauSchedule(1.0, 1, 1, 0.5, 0, rel_tol=0.1).improves(-3.2, -3.0)


def test_a_diverged_restart_is_dropped_and_all_diverging_is_an_error() -> None:
    def build(gen: torch.Generator) -> torch.nn.Module:
        net = torch.nn.Linear(1, 1)
        net.weight.data.fill_(torch.rand((), generator=gen).item())
        return net

    scores = iter([math.nan, 2.0, 1.0])
    calls: list[tuple[int, int]] = []
    best = train_restarts(0, 3, 10, build, lambda net, gen, report: [report(1.0) for _ in range(3)] and 3,
                          lambda net: (next(scores), 0.0, 0.0), progress=lambda s, t, l: calls.append((s, t)))
    assert best.info.restart == 2 and best.info.final_loss == 1.0 and math.isnan(best.info.restart_losses[0])
    assert calls[-1] == (30, 30)
    with pytest.raises(RuntimeError, match="diverged in every restart"):
        train_restarts(0, 2, 10, build, lambda net, gen, report: 1, lambda net: (math.inf, 0.0, 0.0))


@pytest.mark.parametrize("method", ["pecan", "segma", "jointvae-low"])
def test_training_leaves_the_global_rngs_alone(method: str) -> None:
    from pecan.methods import METHODS

    x = np.stack([np.stack([np.linspace(0, 1 + a, 8), np.full(8, b)], 1) for a in (0, 1) for b in (0, 1)] * 2)
    labels = np.array([0, 1, 2, 3, -1, -1, -1, -1]) if method == "pecan" else np.array([0, 0, 1, 1] * 2)
    torch.manual_seed(123)
    np.random.seed(5)
    before, np_before = torch.get_rng_state(), np.random.get_state()[1].copy()
    METHODS[method](x, labels, n_tasks=2, style_dim=2, seed=0, max_steps=20)
    assert torch.equal(torch.get_rng_state(), before) and np.array_equal(np.random.get_state()[1], np_before)


def test_one_label_check_names_the_problem() -> None:
    assert check_label_values([0, -1, 2], 3, 3).tolist() == [0, -1, 2]
    for bad, message in [([0, 1], "shape \\(3,\\)"), ([0.5, 1, 1], "integers"), (["a", "b", "c"], "integers"),
                         ([0, -2, 1], "-1 \\(unlabeled\\) or >= 0; got \\[-2\\]"),
                         ([0, 3, 1], "task_labels out of range: 3 classes allow 0..2; got \\[3\\]"),
                         (None, "task_labels are required")]:
        with pytest.raises(ValueError, match=message):
            check_label_values(bad, 3, 3, "task_labels")


def _restarts_with(losses: list[float], passes: list[bool], n_restarts: int, extra: int, with_test: bool = True):
    """train_restarts on fake restarts: restart r scores losses[r] and passes the test iff passes[r];
    returns the result and the generator seeds of the restarts that were built."""
    built: list[int] = []

    def build(gen: torch.Generator) -> torch.nn.Module:
        built.append(gen.initial_seed())
        net = torch.nn.Linear(1, 1)
        net.restart = len(built) - 1  # which restart this is, for the fake test and score
        return net

    best = train_restarts(
        0, n_restarts, 10, build, lambda net, gen, report: 1, lambda net: (losses[net.restart], 0.0, 0.0),
        acceptable=(lambda net: passes[net.restart]) if with_test else None, extra_restarts=extra,
    )
    return best, built


def test_without_a_test_or_extras_the_lowest_loss_wins_as_before() -> None:
    best, built = _restarts_with([2.0, 1.0, 0.5], [True] * 3, 2, 3, with_test=False)
    assert best.info.restart == 1 and len(built) == 2  # no test: the extras are never used


def test_a_restart_that_passes_beats_a_lower_loss_that_fails() -> None:
    best, built = _restarts_with([0.1, 0.9], [False, True], 2, 4)
    assert best.info.restart == 1 and best.info.final_loss == 0.9 and len(built) == 2


def test_extra_restarts_are_trained_until_one_passes_with_the_same_first_generators() -> None:
    best, built = _restarts_with([0.1, 0.2, 0.3, 0.8, 0.05, 0.0], [False, False, False, True, True, True], 2, 4)
    assert best.info.restart == 3 and len(built) == 4 and best.info.restart_losses == [0.1, 0.2, 0.3, 0.8]
    assert built == [g.initial_seed() for g in restart_generators(0, 6)][:4]
    assert built[:2] == [g.initial_seed() for g in restart_generators(0, 2)]


def test_when_no_restart_passes_all_extras_run_and_the_lowest_loss_wins() -> None:
    best, built = _restarts_with([0.5, 0.4, 0.3, 0.6], [False] * 4, 2, 2)
    assert best.info.restart == 2 and len(built) == 4


def test_negative_extra_restarts_are_refused() -> None:
    with pytest.raises(ValueError, match="extra_restarts must be >= 0"):
        _restarts_with([0.1], [True], 1, -1)


def test_build_extra_builds_only_the_extra_restarts() -> None:
    kinds: list[str] = []

    def builder(kind: str):
        def build(gen: torch.Generator) -> torch.nn.Module:
            kinds.append(kind)
            net = torch.nn.Linear(1, 1)
            net.restart = len(kinds) - 1
            return net
        return build

    losses, passes = [0.1, 0.2, 0.3, 0.05], [False, False, False, True]
    best = train_restarts(
        0, 2, 10, builder("first"), lambda net, gen, report: 1, lambda net: (losses[net.restart], 0.0, 0.0),
        acceptable=lambda net: passes[net.restart], extra_restarts=3, build_extra=builder("extra"),
    )
    assert kinds == ["first", "first", "extra", "extra"] and best.info.restart == 3


def _challenged(losses: list[float], winner_passes: bool, n_restarts: int = 2, extra: int = 0,
                passes: list[bool] | None = None):
    """train_restarts with a `check_winner` that passes iff `winner_passes`; returns (best, kinds)."""
    kinds: list[str] = []

    def builder(kind: str):
        def build(gen: torch.Generator) -> torch.nn.Module:
            kinds.append(kind)
            net = torch.nn.Linear(1, 1)
            net.restart, net.seed = len(kinds) - 1, gen.initial_seed()
            return net
        return build

    best = train_restarts(
        0, n_restarts, 10, builder("first"), lambda net, gen, report: 1, lambda net: (losses[net.restart], 0.0, 0.0),
        acceptable=None if passes is None else (lambda net: passes[net.restart]), extra_restarts=extra,
        build_extra=builder("extra"), check_winner=lambda net: winner_passes, build_challenger=builder("challenger"),
    )
    return best, kinds


def test_a_winner_that_passes_the_check_faces_no_challenger() -> None:
    best, kinds = _challenged([0.3, 0.2, 0.01], winner_passes=True)
    assert kinds == ["first", "first"] and best.info.restart == 1 and best.info.restart_losses == [0.3, 0.2]


def test_a_winner_that_fails_the_check_loses_to_a_challenger_with_a_lower_loss() -> None:
    best, kinds = _challenged([0.3, 0.2, 0.01], winner_passes=False, extra=3, passes=[True, True, True])
    assert kinds == ["first", "first", "challenger"]  # the unused extra restarts are skipped
    # the challenger has generator n_restarts + extra_restarts, whether or not the extras ran
    assert best.info.restart == 5 and best.net.seed == restart_generators(0, 6)[5].initial_seed()
    assert best.info.restart_losses == [0.3, 0.2, 0.01]


def test_a_challenger_with_a_higher_loss_or_failing_acceptable_does_not_win() -> None:
    best, _ = _challenged([0.3, 0.2, 0.25], winner_passes=False)
    assert best.info.restart == 1 and best.info.final_loss == 0.2
    best, kinds = _challenged([0.3, 0.2, 0.01], winner_passes=False, passes=[True, True, False])
    assert kinds == ["first", "first", "challenger"] and best.info.restart == 1


def test_the_challenger_comes_after_the_extra_restarts() -> None:
    best, kinds = _challenged([0.3, 0.2, 0.5, 0.1], winner_passes=False, extra=1, passes=[False, False, True, True])
    assert kinds == ["first", "first", "extra", "challenger"] and best.info.restart == 3
