"""The measured-style term (`pecan.measured`): bad input, determinism, and what it buys on the toy set."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from pecan import PecanConfig, train_pecan
from pecan.decoded import decoded_metrics, per_point_measure
from pecan.measured import StyleMeasure, measure_all
from pecan.synthetic import make_toy_dataset, select_toy_training_set, toy_label_corners


def toy_style_torch(states: torch.Tensor, task: int) -> torch.Tensor:
    """The toy set's style read back from states: travel (1 + 2 θ1) and bump (0.2 + 0.8 θ2)."""
    if task == 0:
        along, across = states[..., 0], states[..., 1]
    else:
        along, across = states[..., 1], 4.0 - states[..., 0]
    return torch.stack([(along[:, -1] - along[:, 0] - 1.0) / 2.0, (across.amax(-1) - 0.2) / 0.8], dim=-1)


@pytest.fixture(scope="module")
def toy():
    ds = make_toy_dataset()
    idx, lab = select_toy_training_set(ds, 0)
    return ds, idx, lab


def _train(toy, weight: float, seed: int, max_steps: int = 600, with_measure: bool = True):
    ds, idx, lab = toy
    cfg = PecanConfig(n_tasks=2, style_dim=2, max_steps=max_steps, measure_weight=weight)
    measure = StyleMeasure(toy_style_torch, list(ds.task_ids[idx]), [0.1, 0.1]) if with_measure else None
    return train_pecan(ds.states[idx], lab, cfg, seed=seed, label_corners=toy_label_corners(2), style_measure=measure)


def _agreement(model, toy) -> tuple[float, float]:
    """Decoded agreement and out-of-range fraction on a 9 x 9 grid over the labelled codes' box."""
    ds, idx, lab = toy
    codes = model.encode_styles(ds.states[idx][lab >= 0])
    lo, hi = codes.min(axis=0), codes.max(axis=0)
    latent_task = model.encode_tasks(ds.states[idx])
    order = [int(np.bincount(latent_task[ds.task_ids[idx] == k]).argmax()) for k in (0, 1)]
    measure = per_point_measure(lambda s, k: toy_style_torch(torch.tensor(s)[None], k)[0].numpy(), 2)
    result = decoded_metrics(lambda z: model.decode(lo + (z + 1) / 2 * (hi - lo))[:, order], measure, 2,
                             [0.0, 0.0], [1.0, 1.0], [0.1, 0.1], style_dim=2)
    return result.agreement, result.out_of_range


def test_the_toy_measure_reads_the_commanded_style_back() -> None:
    ds = make_toy_dataset()
    for task in (0, 1):
        rows = ds.task_ids == task
        got = toy_style_torch(torch.tensor(ds.states[rows]), task).numpy()
        np.testing.assert_allclose(got, ds.styles[rows], atol=2e-3)  # the bump peaks between samples


@pytest.mark.slow
def test_the_term_makes_one_point_one_style_in_both_tasks(toy) -> None:
    # Measured on seeds 0-3 (600 steps, scale 0.1): agreement without the term 0.28/0.17/0.05/0.40,
    # with measure_weight=1e-3 1.00/1.00/0.99/1.00 and out of range 0.00 (scratch sweep, same grid).
    for seed in (0, 1):
        without, _ = _agreement(_train(toy, 0.0, seed, with_measure=False), toy)
        agree, out_of_range = _agreement(_train(toy, 1e-3, seed), toy)
        assert without < 0.5
        assert agree >= 0.95 and out_of_range <= 0.02


def test_the_term_is_deterministic_and_changes_the_model(toy) -> None:
    a = _train(toy, 1e-3, 3, max_steps=60)
    b = _train(toy, 1e-3, 3, max_steps=60)
    plain = _train(toy, 1e-3, 3, max_steps=60, with_measure=False)
    z = np.array([[0.1, -0.4]])
    np.testing.assert_array_equal(a.decode(z), b.decode(z))
    assert not np.allclose(a.decode(z), plain.decode(z))


def test_a_zero_weight_or_no_measure_trains_the_plain_model(toy) -> None:
    zero = _train(toy, 0.0, 2, max_steps=40)
    plain = _train(toy, 0.0, 2, max_steps=40, with_measure=False)
    z = np.array([[0.3, 0.2]])
    np.testing.assert_array_equal(zero.decode(z), plain.decode(z))


def test_bad_measures_are_refused_with_their_problem(toy) -> None:
    ds, idx, lab = toy
    cfg = PecanConfig(n_tasks=2, style_dim=2, max_steps=5)
    args = (ds.states[idx], lab, cfg)
    with pytest.raises(ValueError, match="one entry per trajectory"):
        train_pecan(*args, style_measure=StyleMeasure(toy_style_torch, [0, 1], [0.1, 0.1]))
    with pytest.raises(ValueError, match="2 finite positive entries"):
        train_pecan(*args, style_measure=StyleMeasure(toy_style_torch, list(ds.task_ids[idx]), [0.1]))
    with pytest.raises(ValueError, match="finite positive"):
        train_pecan(*args, style_measure=StyleMeasure(toy_style_torch, list(ds.task_ids[idx]), [0.1, -1.0]))
    nan_measure = StyleMeasure(lambda s, k: toy_style_torch(s, k) * float("nan"), list(ds.task_ids[idx]), [0.1, 0.1])
    with pytest.raises(ValueError, match="finite styles"):
        train_pecan(*args, style_measure=nan_measure)
    with pytest.raises(ValueError, match="steps must be >= 2"):
        train_pecan(*args, style_measure=StyleMeasure(toy_style_torch, list(ds.task_ids[idx]), [0.1, 0.1], steps=1))
    with pytest.raises(ValueError, match="measure_weight"):
        PecanConfig(n_tasks=2, style_dim=2, measure_weight=-1.0)
    with pytest.raises(ValueError, match="measure_every must be >= 1"):
        PecanConfig(n_tasks=2, style_dim=2, measure_every=0)


def test_measure_every_k_measures_on_every_kth_step_only(toy) -> None:
    ds, idx, lab = toy
    calls: list[int] = []

    def counting(states: torch.Tensor, task: int) -> torch.Tensor:
        calls.append(states.shape[0])
        return toy_style_torch(states, task)

    def run(every: int) -> int:
        calls.clear()
        # no challenger: 12 steps leave demos in the wrong latent task, which would train one more
        cfg = PecanConfig(n_tasks=2, style_dim=2, max_steps=12, n_restarts=1, patience=50, measure_every=every,
                          group_challenger=False)
        train_pecan(ds.states[idx], lab, cfg, seed=0, label_corners=toy_label_corners(2),
                    style_measure=StyleMeasure(counting, list(ds.task_ids[idx]), [0.1, 0.1]))
        return len(calls)

    # the demos' own styles (one call per task context) and the restart's score (one per group)
    setup = 2 + 2
    assert run(1) == setup + 12 * 2  # one call per group and step
    assert run(3) == setup + 4 * 2  # steps 3, 6, 9, 12
    assert run(5) == setup + 2 * 2  # steps 5, 10


def test_measure_all_keeps_row_order_across_contexts() -> None:
    states = torch.arange(5 * 3 * 1, dtype=torch.float32).reshape(5, 3, 1)
    calls: list[str] = []

    def fn(batch: torch.Tensor, context: str) -> torch.Tensor:
        calls.append(context)
        return batch[:, 0, :] + (1000.0 if context == "b" else 0.0)

    measure = StyleMeasure(fn, ["a", "b", "a", "b", "a"], [1.0])
    got = measure_all(measure, states, ["a", "b", "a", "b", "a"]).numpy()[:, 0]
    np.testing.assert_array_equal(got, [0, 1003, 6, 1009, 12])
    assert calls == ["a", "b"]  # one call per distinct context


def test_checkpoints_keep_the_weight_and_older_ones_read_as_trained_without_the_term(tmp_path, toy) -> None:
    model = _train(toy, 1e-3, 0, max_steps=5)
    path = tmp_path / "m.pt"
    model.save(path)
    assert type(model).load(path).config.measure_weight == pytest.approx(1e-3)
    payload = torch.load(path, weights_only=False)
    payload["config"] = model.config.flat_dict()  # a file from before the term held the flat form
    del payload["config"]["measure_weight"], payload["config"]["measure_samples"]
    torch.save(payload, path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        older = type(model).load(path)
    assert older.config.measure_weight == 0.0


def test_checkpoints_holding_the_removed_options_at_their_old_value_load_and_others_are_refused(tmp_path, toy) -> None:
    # Files written before style_centre and measure_transfer_weight were removed hold them in the
    # flat config; at the value every model was trained with they load as before, otherwise the
    # model cannot be run by this code and the error says which option, its value and what to do.
    from pecan.checkpoint import CheckpointError

    model = _train(toy, 1e-3, 0, max_steps=5)
    path = tmp_path / "m.pt"
    model.save(path)
    payload = torch.load(path, weights_only=False)
    old = {**model.config.flat_dict(), "measure_transfer_weight": 1.0, "style_centre": "mean"}
    torch.save({**payload, "config": old}, path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        older = type(model).load(path)
    assert older.config == model.config and older.config.measure_weight == pytest.approx(1e-3)
    assert "style_centre" not in older.config.flat_dict()
    ds, idx, _ = toy
    np.testing.assert_array_equal(older.encode_styles(ds.states[idx]), model.encode_styles(ds.states[idx]))
    for name, value in (("measure_transfer_weight", 3.0), ("style_centre", "labelled")):
        torch.save({**payload, "config": {**old, name: value}}, path)
        with pytest.raises(CheckpointError, match=rf"{name}={value!r}: retrain; this option was removed.*docs/decisions.md"):
            type(model).load(path)


def test_the_removed_options_are_no_settings_any_more() -> None:
    for name, value in (("measure_transfer_weight", 1.0), ("style_centre", "mean")):
        with pytest.raises(TypeError, match=f"no setting '{name}'.*removed"):
            PecanConfig(n_tasks=2, style_dim=2, **{name: value})
        assert not hasattr(PecanConfig(n_tasks=2, style_dim=2), name)
