"""Robot-arm tasks: style tracking, determinism, geometry, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from study.envs import robot as R
from study.envs import robot_geometry as geo
from study.envs.robot_scene import JOINT_LOWER, JOINT_UPPER, SCENE_LOCK, get_scene, quat_from_rpy


@pytest.mark.parametrize("task", R.TASKS)
def test_style_tracks_command_across_range(task: str) -> None:
    lo, hi = R.style_range(task)
    for style in np.linspace(lo, hi, 5):
        q = R.generate_demo(task, float(style))
        assert q.shape == (R.N_STEPS, 6)
        assert abs(R.measure_style(q, task) - style) <= 1.0
        assert R.task_error(q, task) <= 0.5
        np.testing.assert_allclose(q[0], R.start_pose(task))
        assert np.abs(np.diff(q, axis=0)).max() <= R.MAX_JOINT_STEP_RAD


def test_same_range_in_every_task() -> None:
    assert {R.style_range(t) for t in R.TASKS} == {geo.STYLE_RANGE_CM}


def test_min_style_is_a_straight_path_and_max_bends_away_from_user() -> None:
    task = "handover_plate"
    spec = geo.TASK_SPECS[task]
    start, goal = np.asarray(spec.start) * 100, np.asarray(spec.goal) * 100
    chord = (goal - start) / np.linalg.norm(goal - start)

    def deviation(q: np.ndarray) -> np.ndarray:
        rel = R.ee_path_cm(q) - start
        return rel - np.outer(rel @ chord, chord)

    lo, hi = R.style_range(task)
    assert np.linalg.norm(deviation(R.generate_demo(task, lo)), axis=1).max() < 2.0
    bent = deviation(R.generate_demo(task, hi))
    away = geo.away_from_user(spec)
    assert (bent @ away).max() > 15.0  # cm towards the arm's side, away from the user


def test_deterministic_and_seed_varies_shape_not_style() -> None:
    a = R.generate_demo("pour_coffee", 33.0, seed=5)
    R._demo.cache_clear()
    b = R.generate_demo("pour_coffee", 33.0, seed=5)
    np.testing.assert_array_equal(a, b)
    c = R.generate_demo("pour_coffee", 33.0, seed=6)
    assert np.abs(a - c).max() > 1e-3
    assert abs(R.measure_style(c, "pour_coffee") - 33.0) <= 1.0
    a[0, 0] = 99.0  # the returned array is the caller's copy
    assert R.generate_demo("pour_coffee", 33.0, seed=5)[0, 0] != 99.0


@pytest.mark.parametrize("style", [19.0, 45.5, float("nan")])
def test_out_of_range_style_is_refused_with_the_range(style: float) -> None:
    with pytest.raises(ValueError, match=r"\[20, 40\] cm"):
        R.generate_demo("place_cup", style)


def test_unknown_task_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown robot task 'fly'.*handover_plate"):
        R.generate_demo("fly", 30.0)
    with pytest.raises(ValueError, match="unknown robot task"):
        R.measure_style(np.zeros((3, 6)), "fly")


def test_unreachable_waypoint_is_detected() -> None:
    spec = geo.TASK_SPECS["place_cup"]
    with SCENE_LOCK:
        quat = quat_from_rpy(spec.tool_rpy)
        with pytest.raises(ValueError, match="unreachable"):
            R._solve_waypoint("place_cup", 3, np.array([1.4, 0.0, 0.2]), quat, R.start_pose("place_cup"))


def test_bad_joint_paths_are_refused() -> None:
    with pytest.raises(ValueError, match=r"shape \(T >= 2, 6\)"):
        R.measure_style(np.zeros((5, 7)), "place_cup")
    q = R.generate_demo("place_cup", 30.0)
    q[4, 2] = np.nan
    with pytest.raises(ValueError, match="row 4"):
        R.task_error(q, "place_cup")
    q[4, 2] = 1.0
    with pytest.raises(ValueError, match="row 4: joint3"):
        R.task_error(q, "place_cup")


def test_joint_limits_match_the_loaded_urdf() -> None:
    from study.envs.robot_scene import ARM_JOINTS

    with SCENE_LOCK:
        scene = get_scene()
        infos = [scene.p.getJointInfo(scene.arm, j, physicsClientId=scene.client) for j in ARM_JOINTS]
    np.testing.assert_allclose([i[8] for i in infos], JOINT_LOWER, atol=1e-5)
    np.testing.assert_allclose([i[9] for i in infos], JOINT_UPPER, atol=1e-5)


def test_generated_paths_keep_clear_of_user_and_table() -> None:
    with SCENE_LOCK:
        scene = get_scene()
        for task in R.TASKS:
            for style in R.style_range(task):
                for q in R.densify(R.generate_demo(task, style)):
                    assert scene.contacts(q, 0.0) == []


@pytest.mark.slow
@pytest.mark.parametrize("task", R.TASKS)
def test_seeded_variations_track_the_style_everywhere(task: str) -> None:
    lo, hi = R.style_range(task)
    for seed in range(1, 21):
        for style in np.linspace(lo, hi, 6):
            q = R.generate_demo(task, float(style), seed=seed)
            assert abs(R.measure_style(q, task) - style) <= 1.0
            assert R.task_error(q, task) <= 0.5


def test_clip_to_limits_makes_a_decoded_path_acceptable() -> None:
    q = R.generate_demo("place_cup", 30.0)
    q[3, 2] = 0.4  # a decoder overshooting joint3's upper limit
    clipped = R.clip_to_limits(q)
    assert clipped[3, 2] == pytest.approx(JOINT_UPPER[2])
    assert np.isfinite(R.measure_style(clipped, "place_cup"))


def test_concurrent_callers_share_the_scene_safely() -> None:
    from concurrent.futures import ThreadPoolExecutor

    jobs = [(task, style, seed) for task in R.TASKS for style in (21.0, 37.0) for seed in (11, 12)]
    R._demo.cache_clear()
    with ThreadPoolExecutor(max_workers=4) as pool:
        parallel = list(pool.map(lambda job: R.generate_demo(*job), jobs))
        styles = list(pool.map(lambda qj: R.measure_style(qj[0], qj[1][0]), zip(parallel, jobs)))
    R._demo.cache_clear()
    for (task, style, seed), q, measured in zip(jobs, parallel, styles):
        np.testing.assert_array_equal(q, R.generate_demo(task, style, seed=seed))
        assert abs(measured - style) <= 1.0
