"""The styled driver and the style measurement of study.envs.driving."""

from __future__ import annotations

import numpy as np
import pytest

from study.envs.driving import (
    CAR_LENGTH_M,
    DT_S,
    GAP_RANGE_FT,
    N_STEPS,
    SPEED_RANGE_KMH,
    TASKS,
    bumper_distance_m,
    generate_trajectory,
    measure_style,
)

KMH = 1 / 3.6
FT = 0.3048


def _off_grid_styles(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(*SPEED_RANGE_KMH, n), rng.uniform(*GAP_RANGE_FT, n)])


def test_public_constants() -> None:
    assert TASKS == ("highway", "intersection")
    assert SPEED_RANGE_KMH == (40.0, 100.0)
    assert GAP_RANGE_FT == (10.0, 30.0)


@pytest.mark.parametrize("task", TASKS)
def test_trajectory_shape_and_fields(task: str) -> None:
    traj = generate_trajectory(task, 70.0, 20.0)
    assert traj.states.shape == (N_STEPS, 4)
    assert traj.states.dtype == np.float64
    assert traj.dt == DT_S
    assert (traj.task, traj.speed_kmh, traj.gap_ft) == (task, 70.0, 20.0)


@pytest.mark.parametrize("task", TASKS)
def test_off_grid_styles_are_tracked(task: str) -> None:
    for speed, gap in _off_grid_styles(8, seed=TASKS.index(task)):
        traj = generate_trajectory(task, speed, gap)
        measured_speed, measured_gap = measure_style(traj.states, task, traj.dt)
        assert abs(measured_speed - speed) <= 2.0, (speed, gap, measured_speed)
        assert abs(measured_gap - gap) <= 1.0, (speed, gap, measured_gap)
    # the range ends are reachable too
    for speed, gap in ((40.0, 10.0), (100.0, 30.0)):
        traj = generate_trajectory(task, speed, gap)
        assert np.allclose(measure_style(traj.states, task, traj.dt), (speed, gap), atol=0.05)


@pytest.mark.parametrize("task", TASKS)
def test_auto_car_never_reverses_or_touches(task: str) -> None:
    heading_axis = 0 if task == "highway" else 1
    for speed, gap in ((40.0, 10.0), (100.0, 10.0), (73.0, 17.0)):
        s = generate_trajectory(task, speed, gap).states
        assert np.all(np.diff(s[:, heading_axis]) >= -1e-12)
        assert np.all(s[:, 1 - heading_axis] == s[0, 1 - heading_axis])  # exactly in its lane
        assert bumper_distance_m(s, task).min() >= gap * FT - 1e-3


@pytest.mark.parametrize("task", TASKS)
def test_other_car_behaviour_is_fixed(task: str) -> None:
    a = generate_trajectory(task, 40.0, 10.0).states
    b = generate_trajectory(task, 100.0, 30.0).states
    assert np.array_equal(a[:, 2:], b[:, 2:])
    speeds = np.linalg.norm(np.diff(a[:, 2:], axis=0), axis=1) / DT_S / KMH
    assert np.allclose(speeds, speeds[0])  # constant speed


def test_highway_reaches_max_speed_before_following() -> None:
    s = generate_trajectory("highway", 100.0, 30.0).states
    v = np.diff(s[:, 0]) / DT_S / KMH
    gap = bumper_distance_m(s, "highway") / FT
    at_max = np.flatnonzero(v > 99.5)
    following = np.flatnonzero(gap < 30.1)
    assert at_max.size * DT_S >= 3.0  # a plateau of several seconds
    assert at_max[-1] < following[0]
    assert np.allclose(v[-10:], 15.0, atol=0.01)  # then follows the 15 km/h lead car


def test_slowest_highway_style_settles_before_the_end() -> None:
    s = generate_trajectory("highway", 40.0, 10.0).states
    gap = bumper_distance_m(s, "highway") / FT
    assert np.all(np.abs(gap[-10:] - 10.0) < 0.05)


def test_intersection_waits_while_the_crossing_car_passes() -> None:
    s = generate_trajectory("intersection", 100.0, 20.0).states
    dx = np.abs(s[:, 2] - s[:, 0])
    in_front = np.flatnonzero(dx < (CAR_LENGTH_M + 2.0) / 2)  # x-extents overlap
    assert in_front.size > 0
    v = np.linalg.norm(np.diff(s[:, :2], axis=0), axis=1) / DT_S
    assert np.all(v[in_front] < 0.05)
    gap = bumper_distance_m(s, "intersection") / FT
    assert np.allclose(gap[in_front], 20.0, atol=0.05)
    assert s[-1, 1] > 100.0  # crossed and drove on
    assert abs(v[-5:].mean() / KMH - 100.0) < 0.1


def test_generation_is_deterministic_and_seed_free() -> None:
    a = generate_trajectory("intersection", 63.0, 21.0, seed=1).states
    b = generate_trajectory("intersection", 63.0, 21.0, seed=1).states
    c = generate_trajectory("intersection", 63.0, 21.0, seed=7).states
    assert a.tobytes() == b.tobytes() == c.tobytes()


@pytest.mark.parametrize(
    ("speed", "gap", "match"),
    [(39.0, 20.0, "40-100 km/h"), (101.0, 20.0, "40-100 km/h"), (70.0, 9.0, "10-30 ft"),
     (70.0, float("nan"), "10-30 ft"), ("fast", 20.0, "speed must be a number")],
)
def test_style_out_of_range_is_refused(speed, gap, match) -> None:
    with pytest.raises(ValueError, match=match):
        generate_trajectory("highway", speed, gap)


def test_unknown_task_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown driving task 'parking'"):
        generate_trajectory("parking", 70.0, 20.0)
    with pytest.raises(ValueError, match="unknown driving task"):
        measure_style(np.zeros((5, 4)), "parking", 0.2)


def test_bumper_distance_definition() -> None:
    # highway: centres 12 m apart in one lane -> 12 - 5 = 7 m bumper to bumper
    hw = np.array([[0.0, 0.0, 12.0, 0.0]])
    assert bumper_distance_m(hw, "highway")[0] == pytest.approx(7.0)
    # intersection: auto (heading north, 2 m wide, 5 m long) centred at (0, -6.5): front at y = -4;
    # crossing car (heading east) centred at (0, 0): near side at y = -1 -> 3 m
    ix = np.array([[0.0, -6.5, 0.0, 0.0], [0.0, -6.5, -7.5, 0.0]])
    d = bumper_distance_m(ix, "intersection")
    assert d[0] == pytest.approx(3.0)
    # crossing car 4 m short of overlapping in x: nearest corners 4 m by 3 m apart
    assert d[1] == pytest.approx(5.0)


@pytest.mark.parametrize(
    ("states", "dt", "match"),
    [
        (np.zeros((10, 3)), 0.2, r"shape \(T, 4\)"),
        (np.zeros(40), 0.2, r"shape \(T, 4\)"),
        (np.zeros((1, 4)), 0.2, "at least 2 steps"),
        (np.where(np.eye(10, 4) > 0, np.nan, 0.0), 0.2, "NaN or inf"),
        (np.full((10, 4), np.inf), 0.2, "NaN or inf"),
        (np.full((10, 4), 1e6), 0.2, "implausibly far from the scene"),
        ([["a", "b", "c", "d"]] * 3, 0.2, "numeric array"),
        (np.zeros((10, 4)), 0.0, "dt must be a finite positive"),
        (np.zeros((10, 4)), float("nan"), "dt must be a finite positive"),
        (np.zeros((10, 4)), "x", "dt must be a number"),
    ],
)
def test_measure_style_rejects_bad_input(states, dt, match) -> None:
    with pytest.raises(ValueError, match=match):
        measure_style(states, "highway", dt)


def test_measure_style_rejects_implausible_jumps() -> None:
    s = generate_trajectory("highway", 70.0, 20.0).states.copy()
    s[50:, 0] += 12.0  # 12 m in 0.2 s = 216 km/h
    with pytest.raises(ValueError, match=r"auto car between steps 49 and 50.*> 200 km/h"):
        measure_style(s, "highway", DT_S)
    s = generate_trajectory("highway", 70.0, 20.0).states.copy()
    s[80, 3] += 15.0
    with pytest.raises(ValueError, match="other car between steps 79 and 80"):
        measure_style(s, "highway", DT_S)


@pytest.mark.parametrize("task", TASKS)
def test_measure_style_on_noisy_decoded_trajectories(task: str) -> None:
    rng = np.random.default_rng(3)
    for speed, gap in ((40.0, 10.0), (100.0, 30.0), (70.0, 20.0)):
        s = generate_trajectory(task, speed, gap).states
        noisy = s + rng.normal(0.0, 0.05, s.shape)  # 5 cm position noise
        measured = measure_style(noisy, task, DT_S)
        assert abs(measured[0] - speed) <= 2.0 and abs(measured[1] - gap) <= 1.0, measured


@pytest.mark.parametrize("task", TASKS)
def test_measure_style_on_resampled_trajectories(task: str) -> None:
    """A decoder with 30 output steps over the same duration is measured within tolerance."""
    for speed, gap in ((40.0, 10.0), (100.0, 30.0), (85.0, 13.0)):
        s = generate_trajectory(task, speed, gap).states
        t = np.arange(N_STEPS) * DT_S
        tn = np.linspace(0.0, t[-1], 30)
        coarse = np.column_stack([np.interp(tn, t, s[:, j]) for j in range(4)])
        measured = measure_style(coarse, task, tn[1] - tn[0])
        assert abs(measured[0] - speed) <= 2.0 and abs(measured[1] - gap) <= 1.0, measured
