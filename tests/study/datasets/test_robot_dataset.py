"""Study 1 robot data set: composition, labels, participant variation, save/load, CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from study.cli import app
from study.datasets.robot import (
    build_robot_dataset,
    load_robot_dataset,
    participant_seed,
    save_robot_dataset,
)
from study.envs import robot as R
from study.envs.robot_import import write_recorded_csv


def test_composition_and_labels() -> None:
    ds = build_robot_dataset("P01")
    assert ds.trajectories.shape == (8, R.N_STEPS, 6)
    assert ds.tasks == R.TASKS
    assert ds.task_ids.tolist() == [0, 0, 0, 1, 1, 1, 2, 2]
    assert ds.labels.tolist() == [0, -1, 1, 0, -1, 1, 0, 1]
    lo, hi = R.style_range("place_cup")
    np.testing.assert_allclose(ds.commanded_cm[:6], [lo, (lo + hi) / 2, hi] * 2)
    assert np.abs(ds.styles_cm - ds.commanded_cm).max() <= 1.0
    assert ds.task_errors_cm.max() < 0.5
    closest, farthest = ds.styles_cm[ds.labels == 0], ds.styles_cm[ds.labels == 1]
    assert closest.max() < lo + 2.5 and farthest.min() > hi - 2.5


def test_participant_seed_is_a_stable_hash_of_the_code() -> None:
    assert participant_seed("P07") == 2693250722  # sha256-based: the same in every process
    assert build_robot_dataset("P07").seed == 2693250722
    assert build_robot_dataset("P07", seed=3).seed == 3


def test_pour_demos_vary_per_participant_shared_demos_do_not() -> None:
    a, a2, b = build_robot_dataset("P01"), build_robot_dataset("P01"), build_robot_dataset("P02")
    np.testing.assert_array_equal(a.trajectories, a2.trajectories)
    np.testing.assert_array_equal(a.trajectories[:6], b.trajectories[:6])
    assert np.abs(a.trajectories[6:] - b.trajectories[6:]).max() > 1e-3
    assert a.sources[6] != b.sources[6]


def test_save_load_round_trip(tmp_path: Path) -> None:
    ds = build_robot_dataset("P03")
    loaded = load_robot_dataset(save_robot_dataset(ds, tmp_path / "sub" / "robot.npz"))
    np.testing.assert_array_equal(loaded.trajectories, ds.trajectories)
    np.testing.assert_array_equal(loaded.labels, ds.labels)
    np.testing.assert_array_equal(loaded.commanded_cm, ds.commanded_cm)
    assert (loaded.tasks, loaded.sources, loaded.participant_code, loaded.seed) == (
        ds.tasks, ds.sources, ds.participant_code, ds.seed)


def test_load_refuses_other_format_versions(tmp_path: Path) -> None:
    np.savez(tmp_path / "old.npz", format_version=np.array(0))
    with pytest.raises(ValueError, match=r"old\.npz: robot data set format 0, expected 1"):
        load_robot_dataset(tmp_path / "old.npz")


def _pour_csv(tmp_path: Path, name: str, style: float, seed: int = 0) -> Path:
    q = R.generate_demo("pour_coffee", style, seed=seed)
    return write_recorded_csv(tmp_path / name, np.linspace(0.0, 5.0, len(q)), q)


def test_imported_pour_extremes_are_labelled_by_measured_style(tmp_path: Path) -> None:
    far, near = _pour_csv(tmp_path, "far.csv", 38.5, 1), _pour_csv(tmp_path, "near.csv", 21.0, 2)
    ds = build_robot_dataset("P04", pour_files=[far, near])
    assert ds.labels[6:].tolist() == [0, 1]
    assert ds.sources[6:] == (str(near), str(far))
    assert np.isnan(ds.commanded_cm[6:]).all()
    assert abs(ds.styles_cm[6] - 21.0) < 1.0 and abs(ds.styles_cm[7] - 38.5) < 1.0


def test_imported_pour_extremes_must_be_two_distinct_demos_ending_at_the_goal(tmp_path: Path) -> None:
    a, b = _pour_csv(tmp_path, "a.csv", 30.0, 1), _pour_csv(tmp_path, "b.csv", 32.0, 2)
    with pytest.raises(ValueError, match="exactly 2"):
        build_robot_dataset("P05", pour_files=[a])
    with pytest.raises(ValueError, match="must differ by at least 5 cm"):
        build_robot_dataset("P05", pour_files=[a, b])
    wrong = R.generate_demo("place_cup", 20.0)  # a demo of another task ends elsewhere
    other = write_recorded_csv(tmp_path / "other.csv", np.arange(len(wrong)) * 0.2, wrong)
    with pytest.raises(ValueError, match=r"other\.csv: ends .* cm from the pour_coffee goal"):
        build_robot_dataset("P05", pour_files=[a, other])


def test_cli_builds_and_writes_the_data_set(tmp_path: Path) -> None:
    out = tmp_path / "robot_P06.npz"
    result = CliRunner().invoke(app, ["data", "robot", "--participant", "P06", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "8 demos x 20 steps x 6 joints" in result.output
    assert load_robot_dataset(out).participant_code == "P06"
    again = CliRunner().invoke(app, ["data", "robot", "--participant", "P06", "--out", str(out)])
    assert again.exit_code == 1 and "--force" in again.output


def test_cli_imports_pour_recordings_and_reports_bad_files(tmp_path: Path) -> None:
    near, far = _pour_csv(tmp_path, "near.csv", 20.5), _pour_csv(tmp_path, "far.csv", 39.0)
    out = tmp_path / "robot.npz"
    args = ["data", "robot", "--participant", "P08", "--out", str(out)]
    ok = CliRunner().invoke(app, [*args, "--import-pour", str(near), "--import-pour", str(far)])
    assert ok.exit_code == 0, ok.output
    assert str(near) in ok.output
    bad = tmp_path / "bad.csv"
    bad.write_text("t,q1,q2\n0,0,0\n")
    res = CliRunner().invoke(app, [*args, "--force", "--import-pour", str(bad), "--import-pour", str(far)])
    assert res.exit_code == 1
    assert "bad.csv row 1: 2 joint columns" in res.output


def test_the_robot_study_pecan_is_given_the_recorded_tasks_as_its_task_groups(monkeypatch) -> None:
    # issue 14, P03: k-means on the 8 demos' standardised features groups by style (20 vs 40 cm),
    # not by task, so the preparation hands train_pecan the task each demo was recorded in. In
    # state units (radians, the default group_space since) k-means finds the tasks too.
    from pecan.clusters import ClusterStandardizer
    from pecan.codec import TrajectoryCodec
    from study.models import training

    ds = build_robot_dataset("P03")
    codec = TrajectoryCodec.fit(ds.trajectories, 30, "states", "step")
    feats = codec.features(ds.trajectories)
    by_features = ClusterStandardizer.fit(feats, 3, codec.std, 0, space="features")
    assert not np.array_equal(by_features.assign(feats), ds.task_ids)
    np.testing.assert_array_equal(ClusterStandardizer.fit(feats, 3, codec.std, 0).assign(feats), ds.task_ids)
    seen = {}
    monkeypatch.setattr(training, "train_pecan", lambda *a, **kw: seen.update(kw))
    training.robot_trainers(ds)["pecan"](0)
    np.testing.assert_array_equal(seen["task_groups"], ds.task_ids)
    training.robot_trainers(ds, known_tasks=False)["pecan"](0)
    assert seen["task_groups"] is None
