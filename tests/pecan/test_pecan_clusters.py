"""The style encoder's per-cluster standardisation (`pecan.clusters`) and its place in the model."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from pecan import CheckpointError, PecanConfig, PecanModel, train_pecan
from pecan.clusters import ClusterStandardizer, check_groups, separation_ratio
from pecan.codec import TrajectoryCodec
from pecan.synthetic import make_toy_dataset, select_toy_training_set

QUICK = PecanConfig(n_tasks=2, style_dim=2, max_steps=5, n_restarts=1)


def two_offset_tasks(rng: np.random.Generator, n_per_task: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3, 1) trajectories: task 0 near 0 m, task 1 near 1000 m; within each task a style
    adds 0..1 m * step. Returns (trajectories, task ids)."""
    styles = rng.uniform(0.0, 1.0, size=2 * n_per_task)
    tasks = np.repeat([0, 1], n_per_task)
    steps = np.arange(3.0)
    trajs = 1000.0 * tasks[:, None] + styles[:, None] * steps[None, :]
    return trajs[:, :, None], tasks


def fit_on(trajs: np.ndarray, k: int, seed: int = 0) -> tuple[TrajectoryCodec, ClusterStandardizer]:
    codec = TrajectoryCodec.fit(trajs, None, "states", "step")
    return codec, ClusterStandardizer.fit(codec.features(trajs), k, codec.std, seed)


def test_groups_are_the_tasks_and_each_is_centred_and_unit_scaled() -> None:
    trajs, tasks = two_offset_tasks(np.random.default_rng(1))
    codec, std = fit_on(trajs, 2)
    groups = std.assign(codec.features(trajs))
    assert std.n_clusters == 2
    # one group per task (numbered by first member: task 0's trajectories come first)
    np.testing.assert_array_equal(groups, tasks)
    out = std.transform(codec.features(trajs)).astype(np.float64)
    for g in (0, 1):
        member = out[groups == g]
        np.testing.assert_allclose(member.mean(axis=0), 0.0, atol=1e-5)
        # one scale per state dimension: RMS over the group's trajectories and steps is 1
        np.testing.assert_allclose(np.sqrt(np.mean(member**2)), 1.0, rtol=1e-5)
    # pooled features: the within-task style is tiny next to the 1000 m task offset
    pooled = codec.features(trajs)
    assert np.abs(pooled[tasks == 0] - pooled[tasks == 0].mean(axis=0)).max() < 0.01
    assert np.abs(out[tasks == 0]).max() > 0.5


def test_hand_computed_scale_and_new_trajectories_go_to_the_nearest_group() -> None:
    # task 0: styles 0 and 2 (deviations -1, +1 per step, times the step index); task 1 offset 100
    base = np.array([[0.0, 0.0, 0.0], [0.0, 2.0, 4.0], [100.0, 100.0, 100.0], [100.0, 102.0, 104.0]])
    trajs = base[:, :, None]
    codec, std = fit_on(trajs, 2)
    # group 0's mean trajectory is (0, 1, 2); deviations (0, -1, -2) and (0, 1, 2):
    # RMS over 2 trajectories x 3 steps = sqrt((0 + 1 + 4) * 2 / 6) = sqrt(5/3) m
    rms = np.sqrt(5.0 / 3.0)
    new = np.array([[[0.0], [1.5], [3.0]], [[100.0], [101.0], [102.0]]])
    out = std.transform(codec.features(new)).astype(np.float64).reshape(2, 3)
    np.testing.assert_allclose(out[0], np.array([0.0, 0.5, 1.0]) / rms, atol=1e-5)
    np.testing.assert_allclose(out[1], 0.0, atol=1e-5)


def test_a_dimension_a_group_never_moves_stays_zero() -> None:
    rng = np.random.default_rng(2)
    trajs, tasks = two_offset_tasks(rng)
    # second state dimension: constant 0 in task 0, varying in task 1
    second = np.where(tasks[:, None] == 1, rng.normal(0, 5, size=(len(tasks), 3)), 0.0)
    trajs = np.concatenate([trajs, second[:, :, None]], axis=2)
    codec, std = fit_on(trajs, 2)
    out = std.transform(codec.features(trajs)).reshape(len(trajs), 3, 2)
    assert np.all(np.isfinite(out))
    np.testing.assert_allclose(out[tasks == 0, :, 1], 0.0, atol=1e-4)


def test_a_dimension_a_group_moves_by_a_hair_is_damped_not_blown_up() -> None:
    # one group (k = 1), 4 trajectories x 1 step x 3 state dims, deviations in feature units
    # (codec scale 1): dim 0 moves ±1, dim 1 ±0.01 (rel 1 % < STILL_FRACTION 5 %), dim 2 ±0.06.
    from pecan.objectives import STILL_FRACTION

    feats = np.array([[1.0, 0.01, 0.06], [-1.0, -0.01, -0.06], [1.0, 0.01, 0.06], [-1.0, -0.01, -0.06]])
    std = ClusterStandardizer.fit(feats, 1, np.ones((1, 3)), seed=0)
    out = std.transform(feats).astype(np.float64)
    rms = np.sqrt((out**2).mean(axis=0))
    # the hair leaves with RMS rel / STILL_FRACTION = 0.01 / 0.05 = 0.2 (it was 1, like dim 0);
    # dim 2 (rel 6 %) still counts as moving and keeps unit scale
    np.testing.assert_allclose(rms, [1.0, 0.01 / STILL_FRACTION, 1.0], rtol=1e-6)


def test_same_seed_same_groups_and_json_round_trip() -> None:
    trajs, _ = two_offset_tasks(np.random.default_rng(3))
    _, a = fit_on(trajs, 2, seed=5)
    _, b = fit_on(trajs, 2, seed=5)
    np.testing.assert_array_equal(a.centroids, b.centroids)
    np.testing.assert_array_equal(a.scale, b.scale)
    again = ClusterStandardizer.from_dict(a.to_dict())
    np.testing.assert_array_equal(again.centroids, a.centroids)
    np.testing.assert_array_equal(again.scale, a.scale)


def test_too_few_trajectories_fall_back_to_one_group_with_a_warning() -> None:
    trajs, _ = two_offset_tasks(np.random.default_rng(4), n_per_task=1)
    with pytest.warns(UserWarning, match="too few to find 2 task groups"):
        _, std = fit_on(trajs, 2)
    assert std.n_clusters == 1
    # one requested group: no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert fit_on(trajs, 1)[1].n_clusters == 1


def test_bad_statistics_and_feature_width_are_refused() -> None:
    with pytest.raises(ValueError, match="scale > 0"):
        ClusterStandardizer(centroids=np.zeros((2, 3)), scale=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="cluster scale has shape"):
        ClusterStandardizer(centroids=np.zeros((2, 3)), scale=np.ones((2, 4)))
    std = ClusterStandardizer(centroids=np.zeros((1, 3)), scale=np.ones((1, 3)))
    with pytest.raises(ValueError, match=r"features must have shape \(N, 3\)"):
        std.transform(np.zeros((2, 4)))


def test_config_names_bad_style_normalization() -> None:
    with pytest.raises(ValueError, match="style_normalization must be one of"):
        PecanConfig(n_tasks=2, style_dim=2, style_normalization="task")
    with pytest.raises(ValueError, match='encoder_input="whitened" needs style_normalization="pooled"'):
        PecanConfig(n_tasks=2, style_dim=2, encoder_input="whitened")


@pytest.fixture(scope="module")
def toy_data():
    ds = make_toy_dataset(n_per_axis=3, length=12)
    idx, labels = select_toy_training_set(ds, seed=0, n_random_per_task=2)
    return ds.states[idx], labels


def test_model_encodes_styles_through_the_standardizer(toy_data) -> None:
    trajs, labels = toy_data
    clustered = train_pecan(trajs, labels, QUICK.replace(style_normalization="cluster"), seed=0)
    pooled = train_pecan(trajs, labels, QUICK.replace(style_normalization="pooled"), seed=0)
    assert clustered.standardizer is not None and clustered.standardizer.n_clusters == 2
    assert pooled.standardizer is None
    feats = torch.from_numpy(clustered.codec.features(trajs))
    expected = clustered.net.style(torch.from_numpy(clustered.standardizer.transform(feats.numpy())))
    np.testing.assert_allclose(clustered.encode_styles(trajs), expected.detach().double().numpy(), atol=1e-6)
    # the same weights fed pooled features would give other codes: the standardiser is used
    assert not np.allclose(clustered.encode_styles(trajs), clustered.net.style(feats).detach().numpy(), atol=1e-3)


def test_checkpoint_keeps_the_standardizer_and_reads_format_1(tmp_path, toy_data) -> None:
    trajs, labels = toy_data
    model = train_pecan(trajs, labels, QUICK, seed=0)
    path = tmp_path / "model.pt"
    model.save(path)
    loaded = PecanModel.load(path)
    np.testing.assert_array_equal(loaded.encode_styles(trajs), model.encode_styles(trajs))
    np.testing.assert_array_equal(loaded.standardizer.scale, model.standardizer.scale)

    payload = torch.load(path, weights_only=True)
    missing = tmp_path / "missing.pt"
    torch.save({**payload, "standardizer": None}, missing)
    with pytest.raises(CheckpointError, match="missing.pt: .*cluster statistics are missing"):
        PecanModel.load(missing)
    wide = tmp_path / "wide.pt"
    stats = model.standardizer.to_dict()
    stats = {key: rows + [1.0] if key == "metric" else [row + [1.0] for row in rows]
             for key, rows in stats.items() if key != "signs"}
    torch.save({**payload, "standardizer": stats}, wide)
    with pytest.raises(CheckpointError, match="wide.pt: .*cluster statistics have 61 features; the normaliser has 60"):
        PecanModel.load(wide)

    # a format-1 file (written before the standardiser existed) loads as a pooled model
    old_model = train_pecan(trajs, labels, QUICK.replace(style_normalization="pooled"), seed=0)
    old_model.save(path)
    payload = torch.load(path, weights_only=True)
    config = {k: v for k, v in payload["config"].items() if k != "style_normalization"}
    v1 = {k: v for k, v in payload.items() if k != "standardizer"}
    old = tmp_path / "old.pt"
    torch.save({**v1, "format_version": 1, "config": config}, old)
    reread = PecanModel.load(old)
    assert reread.config.style_normalization == "pooled" and reread.standardizer is None
    np.testing.assert_array_equal(reread.encode_styles(trajs), old_model.encode_styles(trajs))


def test_aligned_negates_a_mirrored_group_and_keeps_a_shifted_one() -> None:
    """Task 1 = task 0 shifted by 50 (the style points the same way): signs +1, +1; task 1 =
    task 0 times -1 (mirrored) or mirrored and shifted: task 1's group is negated, so one labelled
    style's standardised rows match in both groups."""
    t = np.linspace(0.0, 1.0, 12)
    styles = np.r_[0.5, 1.5, np.random.default_rng(2).uniform(0.5, 1.5, size=6)]
    labels = np.array(([0, 1] + [-1] * 6) * 2)
    cfg = QUICK.replace(style_dim=1)
    shifted = np.stack([np.stack([t, s * t + 50.0 * k], axis=1) for k in (0, 1) for s in styles])
    mirrored = np.stack([np.stack([t, (1 - 2 * k) * s * t], axis=1) for k in (0, 1) for s in styles])
    both_ways = np.stack([np.stack([t, (1 - 2 * k) * s * t + 50.0 * k], axis=1) for k in (0, 1) for s in styles])
    a = train_pecan(shifted, labels, cfg, seed=0)
    assert a.config.style_normalization == "aligned"  # the default
    np.testing.assert_array_equal(a.standardizer.signs, [1.0, 1.0])
    assert a.info.alignment == pytest.approx(1.0, abs=1e-6)
    for trajs in (mirrored, both_ways):
        b = train_pecan(trajs, labels, cfg, seed=0)
        assert b.info.alignment == pytest.approx(-1.0, abs=1e-6)  # measured before the signs
        feats = b.codec.features(trajs)
        groups = b.standardizer.assign(feats)
        np.testing.assert_array_equal(groups, np.repeat([0, 1], 8))
        np.testing.assert_array_equal(b.standardizer.signs, [1.0, -1.0])
        within = b.standardizer.transform(feats)
        for row in (0, 1):  # the labelled extremes of task 0 and task 1 now look alike
            np.testing.assert_allclose(within[row], within[8 + row], atol=1e-4)
        # what the model feeds its style encoder is the aligned rows
        np.testing.assert_allclose(b._style_input(torch.from_numpy(feats)).numpy(), within)
    # "both" still feeds the pooled and the standardised features side by side
    c = train_pecan(mirrored, labels, cfg.replace(style_normalization="both"), seed=0)
    assert c.net.style_encoder[0].in_features == 2 * c.codec.n_features and c.standardizer.signs is None
    feats = c.codec.features(mirrored)
    assert separation_ratio(feats, c.standardizer.assign(feats)) == pytest.approx(c.info.separation)
    assert separation_ratio(feats, np.zeros(len(feats), dtype=int)) == 0.0


def test_aligned_keeps_signs_without_labels_to_compare_and_refuses_bad_signs() -> None:
    trajs, tasks = two_offset_tasks(np.random.default_rng(1))
    codec, std = fit_on(trajs, 2)
    feats = codec.features(trajs)
    # no labels, or no class in both groups: nothing says a group is reversed
    for labels in (np.full(len(trajs), -1), np.where(tasks == 0, 0, 1)):
        np.testing.assert_array_equal(std.aligned(feats, tasks, labels).signs, [1.0, 1.0])
    # class 0 = the lowest style of task 0 and the highest of task 1: task 1 reads reversed
    rise = trajs[:, -1, 0] - trajs[:, 0, 0]
    labels = np.full(len(trajs), -1)
    for task, low_class in ((0, 0), (1, 1)):
        rows = np.flatnonzero(tasks == task)
        labels[rows[np.argmin(rise[rows])]], labels[rows[np.argmax(rise[rows])]] = low_class, 1 - low_class
    flipped = std.aligned(feats, tasks, labels)
    np.testing.assert_array_equal(flipped.signs, [1.0, -1.0])
    np.testing.assert_allclose(flipped.transform(feats)[6:], -std.transform(feats)[6:])
    np.testing.assert_allclose(flipped.transform(feats)[:6], std.transform(feats)[:6])
    # the signs survive a round trip; a dict without them (older checkpoints) has none
    again = ClusterStandardizer.from_dict(flipped.to_dict())
    np.testing.assert_array_equal(again.signs, [1.0, -1.0])
    assert ClusterStandardizer.from_dict(std.to_dict()).signs is None
    for bad in ([1.0, 0.5], [1.0, -1.0, 1.0]):
        with pytest.raises(ValueError, match="signs must be 2 values of"):
            ClusterStandardizer(centroids=std.centroids, scale=std.scale, signs=np.array(bad))


def test_the_retired_auto_switch_is_refused_with_its_replacement() -> None:
    with pytest.raises(ValueError, match='style_normalization=\'auto\' was retired; use style_normalization="aligned"'):
        PecanConfig(n_tasks=2, style_dim=2, style_normalization="auto")


def test_label_alignment_values_and_bad_input() -> None:
    from pecan.clusters import label_alignment

    x = np.array([[1.0, 0.0], [-1.0, 0.0], [-1.0, 0.0], [1.0, 0.0]])
    groups = np.array([0, 0, 1, 1])
    assert label_alignment(x, groups, np.array([0, 1, 0, 1])) == pytest.approx(-1.0)  # mirrored
    assert label_alignment(x, groups, np.array([0, 1, 1, 0])) == pytest.approx(1.0)  # same way
    # styles in disjoint coordinates (driving's tasks): orthogonal
    y = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    assert label_alignment(y, groups, np.array([0, 1, 0, 1])) == pytest.approx(0.0)
    # no class in two groups, or none labelled: nothing to compare
    assert np.isnan(label_alignment(x, groups, np.array([0, 0, 1, 1])))
    assert np.isnan(label_alignment(x, groups, np.full(4, -1)))
    with pytest.raises(ValueError, match="standardized must be"):
        label_alignment(x, groups[:3], np.zeros(4, dtype=int))
    with pytest.raises(ValueError, match="finite"):
        label_alignment(np.full((4, 2), np.nan), groups, np.zeros(4, dtype=int))


# ------------------------------------------------------------------ known task groups (issue 14, robot P03)
def close_tasks_wide_styles() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(8, 4, 1) trajectories of 2 tasks 1 m apart whose styles spread 10 m: each task at styles
    0, 1, 9, 10 (m per step). Returns (trajectories, task ids, style ids 0 = low / 1 = high)."""
    tasks = np.repeat([0, 1], 4)
    styles = np.tile([0.0, 1.0, 9.0, 10.0], 2)
    steps = np.arange(4.0)
    trajs = 1.0 * tasks[:, None] + styles[:, None] * steps[None, :]
    return trajs[:, :, None], tasks, (styles > 5).astype(int)


def test_kmeans_groups_by_style_when_tasks_lie_closer_than_styles_spread() -> None:
    # The robot-arm P03 cause in small: k-means finds the style, not the task.
    trajs, tasks, style_ids = close_tasks_wide_styles()
    codec, std = fit_on(trajs, 2)
    np.testing.assert_array_equal(std.assign(codec.features(trajs)), style_ids)


def test_known_groups_replace_kmeans() -> None:
    trajs, tasks, _ = close_tasks_wide_styles()
    codec = TrajectoryCodec.fit(trajs, None, "states", "step")
    feats = codec.features(trajs)
    numbered = np.where(tasks == 0, 7, 3)  # any integers: numbered by first appearance
    by_features = ClusterStandardizer.fit(feats, 2, codec.std, seed=0, groups=numbered, space="features")
    in_metres = ClusterStandardizer.fit(feats, 2, codec.std, seed=0, groups=numbered, space="states")
    for std in (by_features, in_metres):  # the given groups, whatever the metric
        np.testing.assert_allclose(std.centroids, np.stack([feats[tasks == 0].mean(0), feats[tasks == 1].mean(0)]),
                                   atol=1e-6)
    # nearest-centroid assignment of such data depends on the metric: in feature units the shared
    # first step (std floored, so blown up) decides and gives the tasks; in metres the style does
    np.testing.assert_array_equal(by_features.assign(feats), tasks)
    assert in_metres.assign(feats).tolist() == [0, 0, 1, 1, 0, 0, 1, 1]


@pytest.mark.parametrize("groups, match", [
    (np.zeros(7, dtype=int), "8 integers"),
    (np.linspace(0, 1, 8), "8 integers"),
    (np.zeros(8, dtype=int), "exactly 2 distinct groups"),
    (np.arange(8) % 3, r"exactly 2 distinct groups .*got 3: \[0, 1, 2\]"),
])
def test_bad_known_groups_are_refused(groups: np.ndarray, match: str) -> None:
    trajs, _, _ = close_tasks_wide_styles()
    with pytest.raises(ValueError, match=match):
        check_groups(groups, 8, 2)
    with pytest.raises(ValueError, match=match):
        train_pecan(trajs, np.tile([0, -1, -1, 1], 2), PecanConfig(n_tasks=2, style_dim=1, max_steps=2, n_restarts=1),
                    task_groups=groups)


def test_train_pecan_uses_the_task_groups_it_is_given() -> None:
    trajs, tasks, style_ids = close_tasks_wide_styles()
    # feature units: there the nearest group mean of each trajectory is its task's (see above)
    cfg = PecanConfig(n_tasks=2, style_dim=1, seq_len=None, max_steps=3, n_restarts=1, group_space="features")
    labels = np.tile([0, -1, -1, 1], 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        guessed = train_pecan(trajs, labels, cfg, seed=0)
        given = train_pecan(trajs, labels, cfg, seed=0, task_groups=tasks)
    feats = guessed.codec.features(trajs)
    np.testing.assert_array_equal(guessed.standardizer.assign(feats), style_ids)
    np.testing.assert_array_equal(given.standardizer.assign(feats), tasks)
    # the separation the "auto" style input is chosen by is measured on the given groups
    assert given.info.separation == pytest.approx(separation_ratio(feats, tasks))


def test_known_groups_a_trajectory_lies_nearer_another_group_of_are_warned_about() -> None:
    trajs, tasks, _ = close_tasks_wide_styles()
    cfg = PecanConfig(n_tasks=2, style_dim=1, max_steps=2, n_restarts=1)  # 30 resampled steps: the
    # 1 m task offset of the first step no longer outweighs the styles, nearest means go by style
    with pytest.warns(UserWarning, match="4 of 8 trajectories lie nearer another task group"):
        train_pecan(trajs, np.tile([0, -1, -1, 1], 2), cfg, seed=0, task_groups=tasks)


def _task_offset_against_many_style_columns(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two tasks 2 m apart in one state dimension; a style that moves two other dimensions by at
    most 2 cm, at every step. In state units the tasks are far apart; standardised per step and
    dimension, the style's 20 columns outweigh the task's 10. Returns features, (T, D) std, tasks."""
    rng = np.random.default_rng(seed)
    steps, n = 10, 24
    tasks = np.repeat([0, 1], n // 2)
    style = np.tile(np.linspace(0.0, 1.0, n // 2), 2)
    t = np.arange(1, steps + 1) / steps
    x = np.zeros((n, steps, 3))
    x[:, :, 0] = np.where(tasks == 0, -1.0, 1.0)[:, None] + 0.01 * rng.standard_normal((n, steps))
    x[:, :, 1] = 0.02 * style[:, None] * t
    x[:, :, 2] = 0.02 * style[:, None] * t**2
    mean, std = x.mean(axis=0), x.std(axis=0) + 1e-9
    return ((x - mean) / std).reshape(n, -1), std, tasks


def test_groups_are_found_in_state_units_where_standardised_features_group_by_style() -> None:
    feats, std, tasks = _task_offset_against_many_style_columns()
    by_features = ClusterStandardizer.fit(feats, 2, std, seed=0, space="features")
    in_states = ClusterStandardizer.fit(feats, 2, std, seed=0, space="states")
    assert by_features.metric is None and by_features.assign(feats).tolist() != tasks.tolist()
    assert in_states.assign(feats).tolist() == tasks.tolist()
    np.testing.assert_array_equal(in_states.metric, std.reshape(-1))
    back = ClusterStandardizer.from_dict(in_states.to_dict())
    np.testing.assert_array_equal(back.metric, in_states.metric)
    legacy = {k: v for k, v in in_states.to_dict().items() if k != "metric"}  # a file from before
    assert ClusterStandardizer.from_dict(legacy).metric is None
    with pytest.raises(ValueError, match="space must be one of"):
        ClusterStandardizer.fit(feats, 2, std, seed=0, space="pooled")
    with pytest.raises(ValueError, match="cluster metric must be 30 finite values > 0"):
        ClusterStandardizer(in_states.centroids, in_states.scale, metric=np.zeros(30))
