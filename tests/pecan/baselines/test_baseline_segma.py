"""SeGMA baseline and its Cramér–Wold distance: behaviour on a tiny synthetic two-task set."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.special import hyp1f1

from pecan.baselines.cramer_wold import cramer_wold_sq, phi, silverman_gamma
from pecan.baselines.segma import SegmaConfig, SegmaModel, train_segma


def toy_set(n_per_task: int = 6, length: int = 12, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two tasks with different shapes, a 2D style (a, b) in [0, 1]² per trajectory."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, length)
    trajs, tasks, styles = [], [], []
    for task in (0, 1):
        for _ in range(n_per_task):
            a, b = rng.uniform(0, 1, 2)
            if task == 0:
                cols = [(1 + a) * t, b * np.sin(np.pi * t), np.ones_like(t)]
            else:
                cols = [-(1 + b) * t, a * t**2, np.zeros_like(t)]
            trajs.append(np.stack(cols, 1))
            tasks.append(task)
            styles.append((a, b))
    return np.stack(trajs), np.asarray(tasks), np.asarray(styles)


FAST = SegmaConfig(n_tasks=2, style_dim=2, max_steps=800, min_steps=200, n_restarts=1)


@pytest.fixture(scope="module")
def trained() -> tuple[SegmaModel, np.ndarray, np.ndarray]:
    x, tasks, _ = toy_set()
    return train_segma(x, tasks, FAST, seed=0), x, tasks


@pytest.mark.parametrize("dim", [1, 2, 3, 5])
def test_phi_matches_the_confluent_hypergeometric_function(dim: int) -> None:
    s = torch.tensor([0.0, 0.3, 2.0, 10.0, 60.0], dtype=torch.float64)
    assert np.allclose(phi(s, dim).numpy(), hyp1f1(0.5, dim / 2, -s.numpy()), atol=1e-10)


def test_the_exponent_floor_leaves_phi_and_its_gradient_unchanged_far_apart() -> None:
    """Far-apart latents (s up to 1e4) send most quadrature exponents below EXP_FLOOR; raising
    them to it must not change φ or its derivative in float32 (the values SeGMA trains with)."""
    from pecan.baselines.cramer_wold import EXP_FLOOR, _jacobi

    s = torch.tensor([0.0, 0.5, 30.0, 300.0, 3000.0, 1e4], dtype=torch.float32, requires_grad=True)
    t2, w = (torch.as_tensor(a, dtype=torch.float32) for a in _jacobi(6))
    e = torch.exp(-s.detach().unsqueeze(-1) * t2)  # no floor
    assert (-s.detach().unsqueeze(-1) * t2).min() < EXP_FLOOR  # the floor is reached
    value = phi(s, 6)
    value.sum().backward()
    assert torch.equal(value.detach(), e @ w)
    assert torch.equal(s.grad, -(e @ (w * t2)))
    # the 64-node quadrature itself is exact to 1e-6 up to s ~ 300 (beyond, it underestimates φ:
    # 0.0148 against 0.0275 at s = 3000, with or without the floor)
    assert np.allclose(value.detach().numpy()[:4], hyp1f1(0.5, 3.0, -s.detach().numpy()[:4]), rtol=1e-5)


def test_cramer_wold_is_small_for_a_sample_of_the_mixture_and_grows_when_it_is_off() -> None:
    gen = torch.Generator().manual_seed(0)
    means = torch.tensor([[3.0, 0.0], [-3.0, 0.0]], dtype=torch.float64)
    z = torch.cat([torch.randn(400, 2, generator=gen, dtype=torch.float64) + m for m in means])
    on = float(cramer_wold_sq(z, means))
    assert on < 3e-3
    assert float(cramer_wold_sq(z + 2.0, means)) > 50 * on
    assert float(cramer_wold_sq(z * 0.2, means)) > 50 * on
    assert silverman_gamma(16) == pytest.approx((4 / 48) ** 0.4)


def test_segma_with_task_labels_separates_the_tasks_perfectly(trained) -> None:
    model, x, tasks = trained
    assert (model.encode_tasks(x) == tasks).mean() == 1.0  # labels fix which component is which
    assert model.encode_styles(x).shape == (len(x), 2)


def test_segma_decode_moves_a_style_between_tasks_by_the_mean_difference(trained) -> None:
    model, x, _ = trained
    lat_task = model.encode_tasks(x[:1])[0]
    style = model.encode_styles(x[:1])[0]
    # decoding the style in its own task reproduces the reconstruction
    assert np.allclose(model.decode(style, task=int(lat_task)), model.reconstruct(x[:1])[0], atol=1e-5)
    both = model.decode(style)
    assert both.shape == (2, *x.shape[1:])
    assert np.allclose(both[1 - lat_task], model.decode(style, task=1 - int(lat_task)), atol=1e-5)
    err = np.mean((model.reconstruct(x) - x) ** 2)
    assert err < 0.05 * np.var(x)


def test_segma_is_deterministic_and_round_trips_through_a_checkpoint(trained, tmp_path) -> None:
    model, x, tasks = trained
    again = train_segma(x, tasks, FAST, seed=0)
    assert np.array_equal(again.encode_styles(x), model.encode_styles(x))
    path = tmp_path / "segma.pt"
    model.save(path)
    loaded = SegmaModel.load(path)
    assert np.array_equal(loaded.encode_styles(x), model.encode_styles(x))
    assert np.array_equal(loaded.decode(np.zeros(2)), model.decode(np.zeros(2)))


def test_segma_bad_input_is_named() -> None:
    x, tasks, _ = toy_set(3)
    with pytest.raises(ValueError, match="task_labels out of range"):
        train_segma(x, np.full(len(x), 5), FAST)
    with pytest.raises(ValueError, match="shape"):
        train_segma(x, tasks[:-1], FAST)
    bad = x.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        train_segma(bad, tasks, FAST)


def test_segma_checkpoint_errors_name_the_file(tmp_path, trained) -> None:
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="junk.pt"):
        SegmaModel.load(junk)
    model, x, _ = trained
    with pytest.raises(ValueError, match="z must have shape"):
        model.decode(np.zeros(3))
    with pytest.raises(ValueError, match="task must be"):
        model.decode(np.zeros(2), task=2)
    with pytest.raises(ValueError, match="state dimensions"):
        model.encode_tasks(x[:, :, :2])


def test_restarts_keep_the_lowest_training_loss_and_the_first_is_the_same_with_fewer() -> None:
    x, tasks, _ = toy_set(3)
    cfg = SegmaConfig(2, 2, max_steps=100, min_steps=100, n_restarts=2)
    model = train_segma(x, tasks, cfg, seed=4)
    losses = model.info.restart_losses
    assert len(losses) == 2 and model.info.final_loss == min(losses) and losses[0] != losses[1]
    one = train_segma(x, tasks, SegmaConfig(2, 2, max_steps=100, min_steps=100, n_restarts=1), seed=4)
    assert one.info.restart_losses == losses[:1]


def _cramer_wold_reference(z: torch.Tensor, means: torch.Tensor) -> torch.Tensor:
    """The distance as written in the module docstring: full n × n matrices, all 64 Gauss–Jacobi
    nodes, autograd through every term (the implementation before the vectorised one)."""
    from scipy.special import roots_jacobi

    d, g = z.shape[1], silverman_gamma(z.shape[0])
    nodes, weights = roots_jacobi(64, (d - 3) / 2, (d - 3) / 2)
    t2, w = torch.as_tensor(nodes**2), torch.as_tensor(weights / weights.sum())

    def mean_phi(a: torch.Tensor, b: torch.Tensor, scale: float) -> torch.Tensor:
        s = ((a[:, None] - b[None]) ** 2).sum(-1) / scale
        return (torch.exp(-s[..., None] * t2) * w).sum(-1).mean()

    return (mean_phi(z, z, 4 * g) / (2 * np.sqrt(np.pi * g))
            + mean_phi(means, means, 4 * (1 + g)) / (2 * np.sqrt(np.pi * (1 + g)))
            - 2 * mean_phi(z, means, 2 * (1 + 2 * g)) / np.sqrt(2 * np.pi * (1 + 2 * g)))


@pytest.mark.parametrize("dim", [3, 5, 6])
def test_the_vectorised_cramer_wold_distance_and_its_gradient_match_the_formula(dim: int) -> None:
    gen = torch.Generator().manual_seed(dim)
    z0 = 2 * torch.randn(40, dim, generator=gen, dtype=torch.float64)
    m0 = 3 * torch.randn(3, dim, generator=gen, dtype=torch.float64)
    values, grads = [], []
    for f in (cramer_wold_sq, _cramer_wold_reference):
        z, m = z0.clone().requires_grad_(), m0.clone().requires_grad_()
        v = torch.log(f(z, m))
        v.backward()
        values.append(v.item())
        grads.append((z.grad, m.grad))
    assert values[0] == pytest.approx(values[1], rel=1e-12)
    for new, ref in zip(grads[0], grads[1]):
        torch.testing.assert_close(new, ref, rtol=1e-10, atol=1e-14)


# ------------------------------------------------------------------ minibatch Cramér–Wold term
@pytest.mark.parametrize("dim", [2, 5])
def test_the_minibatch_cramer_wold_estimate_averages_to_the_full_distance(dim: int) -> None:
    """Over every batch of 3 of 8 latents the estimate's mean is the full distance (it is unbiased);
    the minibatches `cw_minibatch` draws average to it within 1 %."""
    import itertools

    from pecan.baselines.cramer_wold import cramer_wold_sq_sampled
    from pecan.baselines.segma import cw_minibatch

    gen = torch.Generator().manual_seed(dim)
    z = 1.5 * torch.randn(8, dim, generator=gen, dtype=torch.float64)
    means = torch.tensor([[2.0] + [0.0] * (dim - 1), [-2.0] + [0.0] * (dim - 1)], dtype=torch.float64)
    full = float(cramer_wold_sq(z, means))
    every = [float(cramer_wold_sq_sampled(z[list(rows)], means, 8)) for rows in itertools.combinations(range(8), 3)]
    assert len(every) == 56 and np.mean(every) == pytest.approx(full, rel=1e-12)
    assert np.std(every) > 0.05 * full  # a batch alone is not the full value: the test can fail
    draws = [float(cramer_wold_sq_sampled(z[cw_minibatch(8, 3, gen)], means, 8)) for _ in range(20000)]
    assert np.mean(draws) == pytest.approx(full, rel=0.01)
    # the whole sample as its own batch is the full distance
    assert float(cramer_wold_sq_sampled(z, means, 8)) == pytest.approx(full, rel=1e-12)
    with pytest.raises(ValueError, match="between 2 and n=8"):
        cramer_wold_sq_sampled(z[:1], means, 8)


def test_cw_minibatch_is_full_batch_up_to_the_batch_size_and_draws_nothing() -> None:
    from pecan.baselines.segma import cw_minibatch

    gen = torch.Generator().manual_seed(3)
    state = gen.get_state().clone()
    assert cw_minibatch(16, 128, gen) is None and cw_minibatch(128, 128, gen) is None
    assert cw_minibatch(500, 0, gen) is None
    assert torch.equal(gen.get_state(), state)  # the generator is untouched: full-batch runs unchanged
    rows = cw_minibatch(129, 128, gen)
    assert rows.shape == (128,) and len(set(rows.tolist())) == 128 and int(rows.max()) <= 128
    with pytest.raises(ValueError, match="cw_batch"):
        SegmaConfig(2, 2, cw_batch=1).validate()


def test_segma_full_batch_when_the_set_fits_in_the_batch_and_seeded_when_it_does_not() -> None:
    x, tasks, _ = toy_set()  # 12 demos
    cfg = dict(max_steps=150, min_steps=150, n_restarts=1)

    def styles(seed: int, cw_batch: int) -> np.ndarray:
        return train_segma(x, tasks, SegmaConfig(2, 2, cw_batch=cw_batch, **cfg), seed=seed).encode_styles(x)

    full = styles(0, 0)
    assert np.array_equal(styles(0, 12), full) and np.array_equal(styles(0, 128), full)
    mini = styles(0, 5)
    assert not np.array_equal(mini, full)  # 5 of 12 latents per step: a different path
    assert np.array_equal(styles(0, 5), mini)  # ... drawn by the seed's generators: reproducible
    assert not np.array_equal(styles(1, 5), mini)


# ------------------------------------------------------------------ the training loop's precomputed terms
def test_the_prepared_cramer_wold_terms_give_the_formulas_values_and_gradients_bit_for_bit() -> None:
    """`CramerWold` (constants worked out once per training) against the distance written out with
    its constants computed in place, as `cramer_wold_sq` / `cramer_wold_sq_sampled` did before:
    the same values and gradients exactly (in this process)."""
    import math

    from pecan.baselines.cramer_wold import CramerWold, _mean_phi_within, _sq_dists, _sum_phi_pairs

    def written_out(zb: torch.Tensor, means: torch.Tensor, n: int) -> torch.Tensor:
        b, dim = zb.shape
        g = silverman_gamma(n)
        if b == n:
            zz = _mean_phi_within(zb, 4 * g, dim) / (2 * math.sqrt(math.pi * g))
        else:
            off = 2.0 * _sum_phi_pairs(zb, 4 * g, dim) / (b * (b - 1))
            zz = (1.0 / n + (n - 1.0) / n * off) / (2 * math.sqrt(math.pi * g))
        mm = _mean_phi_within(means, 4 * (1 + g), dim) / (2 * math.sqrt(math.pi * (1 + g)))
        zm = phi(_sq_dists(zb, means) / (2 * (1 + 2 * g)), dim).mean() / math.sqrt(2 * math.pi * (1 + 2 * g))
        return zz + mm - 2 * zm

    gen = torch.Generator().manual_seed(3)
    for dim in (2, 4):
        z0, m0 = 2 * torch.randn(30, dim, generator=gen), 3 * torch.randn(3, dim, generator=gen)
        rows = torch.randperm(30, generator=gen)[:12]
        prepared = CramerWold(30, dim)
        pairs = [(lambda z, m: written_out(z, m, 30), prepared.full),
                 (lambda z, m: written_out(z[rows], m, 30), lambda z, m: prepared.sampled(z[rows], m))]
        for reference, fast in pairs:
            out = []
            for f in (reference, fast):
                z, m = z0.clone().requires_grad_(), m0.clone().requires_grad_()
                v = torch.log(f(z, m))
                v.backward()
                out.append((v.detach(), z.grad, m.grad))
            for a, b in zip(*out):
                assert torch.equal(a, b)
    assert float(CramerWold(30, 4, gamma=0.5).full(z0, m0)) == float(cramer_wold_sq(z0, m0, gamma=0.5))


def test_labelled_rows_and_the_loss_given_them_match_the_mask_the_loss_makes() -> None:
    from pecan.baselines.cramer_wold import CramerWold
    from pecan.baselines.segma import _SegmaNet, labelled_rows

    assert labelled_rows(torch.tensor([0, 1, 1])) is True
    assert labelled_rows(torch.tensor([-1, -1])) is False
    assert torch.equal(labelled_rows(torch.tensor([0, -1, 1])), torch.tensor([True, False, True]))
    cfg = SegmaConfig(n_tasks=2, style_dim=2)
    torch.manual_seed(0)
    net = _SegmaNet(cfg, 6)
    x = torch.randn(5, 6)
    for labels in (torch.tensor([0, 1, 1, 0, 1]), torch.tensor([0, -1, 1, -1, -1]), torch.full((5,), -1)):
        plain = net.loss(x, labels, cfg)
        prepared = net.loss(x, labels, cfg, None, CramerWold(5, 2), labelled_rows(labels))
        assert torch.equal(plain, prepared)
        g1 = torch.autograd.grad(plain, list(net.parameters()))
        g2 = torch.autograd.grad(prepared, list(net.parameters()))
        assert all(torch.equal(a, b) for a, b in zip(g1, g2))
    # every demo labelled: the loss skips the mask; the masked rows would give the same gradients
    from torch.nn import functional as F

    labels = torch.tensor([0, 1, 1, 0, 1])
    z = torch.randn(5, 2, requires_grad=True)
    mask = labels >= 0
    masked = torch.autograd.grad(F.cross_entropy(net.logits(z[mask]), labels[mask]), [z, net.means])
    direct = torch.autograd.grad(F.cross_entropy(net.logits(z), labels), [z, net.means])
    assert all(torch.equal(a, b) for a, b in zip(masked, direct))
