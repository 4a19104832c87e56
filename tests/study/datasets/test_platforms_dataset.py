"""The platforms data set: styles, retries of failed demos, the versioned cache, its CLI, the
benchmark provider (selection, measure) and the committed file."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from study.datasets import platforms as pds
from study.envs import platforms as P

COMMITTED = Path(__file__).resolve().parents[3] / "data" / "platforms_dataset.npz"


def fake_demo(robot: str, style, seed: int = 0) -> P.PlatformDemo:
    """A demo without the simulator: states that encode the seed, measured = commanded."""
    s = np.asarray(style, dtype=float)
    states = np.full((P.N_STEPS, P.STATE_WIDTH), float(seed % 1000) / 1000.0)
    return P.PlatformDemo(robot, states, s, s.copy(), float(s[0]), np.array([0.0, 0.4, 0.9]), seed)


@pytest.fixture
def no_sim(monkeypatch):
    monkeypatch.setattr(pds.env, "generate_demo", fake_demo)
    monkeypatch.setattr(pds.env, "verify", lambda demo: None)


def test_styles_are_the_8_corners_in_product_order_then_seeded_interior_ones() -> None:
    s = pds.style_grid(seed=0)
    assert s.shape == (20, 3)
    lo, hi = np.array(P.STYLE_LOW), np.array(P.STYLE_HIGH)
    np.testing.assert_allclose(s[:8], lo + (pds.corner_signs() + 1) / 2 * (hi - lo))
    np.testing.assert_array_equal(pds.corner_signs()[1], [-1, -1, 1])  # last dimension fastest
    inner = s[8:]
    assert np.all((inner > lo) & (inner < hi))
    np.testing.assert_array_equal(pds.style_grid(seed=0), s)
    assert not np.allclose(pds.style_grid(seed=1)[8:], inner)


def test_a_failed_demo_is_retried_with_a_new_seed_and_reported(monkeypatch, no_sim) -> None:
    calls = []

    def verify(demo):
        calls.append(demo.seed)
        if demo.seed == 1 * 10 + 0:  # style 1 of the first robot, first attempt
            raise P.DemoFailure("panda: the box ended at [0.1, -0.25, 0.9] m, outside bin2")

    monkeypatch.setattr(pds.env, "verify", verify)
    ds = pds.build_platforms_dataset(seed=0, robots=("kuka",), n_random=1)
    assert len(ds) == 9
    assert ds.demo_seeds[1] == 11  # the retry's seed was kept
    assert len(ds.retries) == 1 and "kuka style 1 seed 10" in ds.retries[0] and "outside bin2" in ds.retries[0]


def test_a_demo_failing_every_seed_stops_the_build_with_its_reason(monkeypatch, no_sim) -> None:
    def verify(demo):
        raise P.DemoFailure("no release found")

    monkeypatch.setattr(pds.env, "verify", verify)
    with pytest.raises(RuntimeError, match=f"failed {pds.MAX_ATTEMPTS} seeds.*no release found"):
        pds.build_platforms_dataset(seed=0, robots=("panda",), n_random=0)


def test_the_file_round_trips_and_a_stale_cache_is_rebuilt(tmp_path, monkeypatch, no_sim) -> None:
    path = tmp_path / "p.npz"
    ds = pds.build_platforms_dataset(seed=2, robots=("panda", "ur5"), n_random=1)
    pds.save_platforms_dataset(ds, path)
    back = pds.load_platforms_dataset(path)
    np.testing.assert_array_equal(back.trajectories, ds.trajectories)
    np.testing.assert_array_equal(back.styles, ds.styles)
    assert back.task_names == P.ROBOTS and back.seed == 2
    builds = []

    def build(seed=0, progress=None):
        builds.append(seed)
        return dataclasses.replace(ds, seed=seed)

    monkeypatch.setattr(pds, "build_platforms_dataset", build)
    assert pds.load_or_build_platforms_dataset(path, seed=2).seed == 2 and builds == []  # cache hit
    pds.save_platforms_dataset(dataclasses.replace(ds, generator_version="0"), path)
    pds.load_or_build_platforms_dataset(path, seed=2)
    assert builds == [2]  # another generator version: rebuilt
    assert pds.load_platforms_dataset(path).generator_version == pds.GENERATOR_VERSION
    path.write_text("not a zip")
    pds.load_or_build_platforms_dataset(path, seed=2)
    assert builds == [2, 2]


def test_a_broken_file_is_named_in_the_error(tmp_path) -> None:
    bad = tmp_path / "bad.npz"
    np.savez(bad, trajectories=np.zeros((2, 3, 13)))
    with pytest.raises(ValueError, match="bad.npz: not a platforms data set"):
        pds.load_platforms_dataset(bad)


def test_cli_writes_reuses_and_rebuilds_the_cache(tmp_path, monkeypatch, no_sim) -> None:
    from study.cli import app

    small = pds.build_platforms_dataset(seed=0, robots=("panda",), n_random=0)
    monkeypatch.setattr(pds, "build_platforms_dataset", lambda seed=0, progress=None: dataclasses.replace(
        small, seed=seed, retries=("panda style 3 seed 30: the box ended outside bin2",)))
    out = tmp_path / "p.npz"
    runner = CliRunner()
    first = runner.invoke(app, ["data", "platforms", "--out", str(out)])
    assert first.exit_code == 0, first.output
    assert "wrote" in first.output and "1 failed attempt(s) retried" in first.output
    assert "panda style 3 seed 30" in first.output
    again = runner.invoke(app, ["data", "platforms", "--out", str(out)])
    assert again.exit_code == 0 and "up to date" in again.output
    other = runner.invoke(app, ["data", "platforms", "--out", str(out), "--seed", "4"])
    assert other.exit_code == 0 and "rebuilding" in other.output
    assert pds.load_platforms_dataset(out).seed == 4
    folder = runner.invoke(app, ["data", "platforms", "--out", str(tmp_path)])
    assert folder.exit_code != 0 and "is a directory" in folder.output


def test_selection_is_8_labelled_corners_plus_1_random_per_robot() -> None:
    from study.benchmark.env_platforms import PlatformsProvider, select_platforms
    from study.benchmark.envs import BenchmarkData

    styles = np.vstack([pds.style_grid(0)] * 3)
    data = BenchmarkData("platforms", np.zeros((60, 5, 13)), np.repeat(np.arange(3), 20), styles, styles,
                         3, 3, label_corners=pds.corner_signs())
    provider = PlatformsProvider()
    sel = select_platforms(data, 0, provider.default_n_random_per_task, "extremes")
    assert len(sel.indices) == 27 and np.sum(sel.labels >= 0) == 24
    mid = (np.array(P.STYLE_LOW) + np.array(P.STYLE_HIGH)) / 2
    for i, lab in zip(sel.indices, sel.labels):
        if lab >= 0:  # the label's corner is the demo's corner of the style box
            np.testing.assert_array_equal(np.sign(styles[i] - mid), data.label_corners[lab])
        else:
            assert i % 20 >= 8
    np.testing.assert_array_equal(select_platforms(data, 0, 1, "extremes").indices, sel.indices)
    assert not np.array_equal(select_platforms(data, 5, 4, "extremes").indices,
                              select_platforms(data, 6, 4, "extremes").indices)
    x = select_platforms(data, 0, 1, "intermediate")
    assert np.all(x.indices[x.labels >= 0] % 20 >= 8)
    with pytest.raises(ValueError, match="exceeds the 12 unlabeled"):
        select_platforms(data, 0, 13, "extremes")
    with pytest.raises(ValueError, match="unknown label_mode"):
        select_platforms(data, 0, 1, "corners")


@pytest.mark.skipif(not COMMITTED.is_file(), reason="data/platforms_dataset.npz not built")
def test_the_committed_data_set_is_complete_and_verified() -> None:
    ds = pds.load_platforms_dataset(COMMITTED)
    assert ds.trajectories.shape[0] == 60 and ds.trajectories.shape[2] == 13
    assert np.bincount(ds.tasks).tolist() == [20, 20, 20]
    assert ds.generator_version == pds.GENERATOR_VERSION
    err = np.abs(ds.measured - ds.styles)
    assert np.all(err <= np.asarray(P.STYLE_TOL))
    assert np.all(np.abs(ds.box_yaw_at_release - ds.styles[:, 0]) <= P.YAW_TOL_DEG)
    for r, robot in enumerate(P.ROBOTS):  # zero padding beyond each robot's joints
        width = P.ARM_DOF[robot] + P.GRIPPER_DOF[robot]
        assert np.all(ds.trajectories[ds.tasks == r][:, :, width:] == 0.0)
    np.testing.assert_allclose(ds.styles[:20], ds.styles[20:40])  # the same styles per robot


@pytest.mark.skipif(not COMMITTED.is_file(), reason="data/platforms_dataset.npz not built")
def test_the_provider_measure_reproduces_the_data_sets_measured_styles() -> None:
    pytest.importorskip("robosuite")
    from study.benchmark.env_platforms import PlatformsProvider

    provider = PlatformsProvider(path=str(COMMITTED))
    data = provider.load()
    for task in range(3):
        own = data.task_ids == task
        np.testing.assert_allclose(provider.measure(data, data.trajectories[own], task), data.measured[own],
                                   atol=1e-9)
    garbage = np.zeros((2,) + data.trajectories.shape[1:])
    assert np.all(np.isnan(provider.measure(data, garbage, 0)))


@pytest.mark.skipif(not COMMITTED.is_file(), reason="data/platforms_dataset.npz not built")
def test_a_stored_panda_demo_is_reproduced_from_its_seed() -> None:
    pytest.importorskip("robosuite")
    ds = pds.load_platforms_dataset(COMMITTED)
    for i in (20, 31):  # a corner and an interior style of the Panda
        demo = P.generate_demo("panda", ds.styles[i], seed=int(ds.demo_seeds[i]))
        # MuJoCo's float64 arithmetic rounds differently on another CPU: on an AMD EPYC host the
        # committed demos come back within 1e-18 rad of what the generating host stored
        np.testing.assert_allclose(demo.states, ds.trajectories[i], rtol=0, atol=1e-9)


@pytest.mark.slow
@pytest.mark.skipif(not COMMITTED.is_file(), reason="data/platforms_dataset.npz not built")
@pytest.mark.parametrize("robot", ["kuka", "ur5"])
def test_stored_kuka_and_ur5_demos_are_reproduced_from_their_seeds(robot) -> None:
    pytest.importorskip("robosuite")
    ds = pds.load_platforms_dataset(COMMITTED)
    i = P.ROBOTS.index(robot) * 20 + 9
    demo = P.generate_demo(robot, ds.styles[i], seed=int(ds.demo_seeds[i]))
    np.testing.assert_allclose(demo.states, ds.trajectories[i], rtol=0, atol=1e-9)  # host rounding, as above
