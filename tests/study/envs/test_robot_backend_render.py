"""Simulated robot backend (plays paths with position control) and headless previews."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from study.envs import robot as R
from study.envs import robot_geometry as geo
from study.envs.robot_backend import ExecutionResult, RobotBackend, SimulatedRobotBackend
from study.envs.robot_scene import SCENE_LOCK, quat_from_rpy

STYLE_AGREEMENT_CM = 1.0
TASK_ERROR_CM = 2.0
# docs/robot.md "Collision checks": at 20 cm the carried plate's rim and the kettle's spout reach
# the user's torso (the object-vs-user check reports it; the demonstrator does not enforce it).
KNOWN_OBJECT_CONTACTS = {("handover_plate", 20.0): ("plate-user",),
                         ("pour_coffee", 20.0): ("kettle-user",)}


@pytest.mark.parametrize("task", R.TASKS)
def test_execution_agrees_with_the_plan(task: str) -> None:
    backend = SimulatedRobotBackend()
    assert isinstance(backend, RobotBackend)
    for style in R.style_range(task):
        plan = R.generate_demo(task, style)
        result = backend.execute(plan, task)
        assert isinstance(result, ExecutionResult)
        assert result.executed_path.shape == plan.shape
        assert abs(result.style_cm - R.measure_style(plan, task)) <= STYLE_AGREEMENT_CM
        assert result.task_error_cm <= TASK_ERROR_CM
        assert result.contacts == KNOWN_OBJECT_CONTACTS.get((task, style), ())
        assert result.max_tracking_error_rad < 0.1


def test_execution_follows_the_commanded_path_not_a_fixed_one() -> None:
    backend = SimulatedRobotBackend()
    near = backend.execute(R.generate_demo("place_cup", 22.0), "place_cup")
    far = backend.execute(R.generate_demo("place_cup", 38.0), "place_cup")
    assert far.style_cm - near.style_cm > 14.0


def test_a_path_into_the_user_reports_the_contact() -> None:
    task = "handover_plate"
    spec = geo.TASK_SPECS[task]
    with SCENE_LOCK:
        quat = quat_from_rpy(spec.tool_rpy)
        inside = R._solve_waypoint(task, 1, np.array([0.50, 0.0, 0.25]), quat, R.start_pose(task))
    path = np.linspace(R.start_pose(task), inside, 10)
    result = SimulatedRobotBackend(duration_s=2.0).execute(path, task)
    assert "user" in result.contacts
    # the planned flange path goes inside the body; the simulated body stops the arm short of it
    assert R.measure_style(path, task) < geo.USER_BODY_RADIUS * 100 < result.style_cm
    assert result.task_error_cm > 2.0


def test_execution_is_bounded_by_a_timeout() -> None:
    with pytest.raises(TimeoutError, match="exceeded"):
        SimulatedRobotBackend(timeout_s=1e-9).execute(R.generate_demo("place_cup", 30.0), "place_cup")


def test_backend_refuses_bad_paths() -> None:
    with pytest.raises(ValueError, match="shape"):
        SimulatedRobotBackend().execute(np.zeros((1, 6)), "place_cup")
    with pytest.raises(ValueError, match="unknown robot task"):
        SimulatedRobotBackend().execute(np.zeros((3, 6)), "juggle")


def test_preview_is_an_animated_gif_of_web_size() -> None:
    data = R.render_path(R.generate_demo("pour_coffee", 30.0), "pour_coffee")
    img = Image.open(io.BytesIO(data))
    assert img.format == "GIF" and img.size == (320, 240)
    assert getattr(img, "n_frames", 1) >= 10
    frames = []
    for k in (0, img.n_frames - 1):
        img.seek(k)
        frames.append(np.asarray(img.convert("RGB"), dtype=int))
    assert np.abs(frames[0] - frames[1]).sum() > 0  # the arm moves


def _path_pixels(png: bytes) -> int:
    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return int(((r > 150) & (g < 90) & (b > 150)).sum())


def test_preview_draws_the_path_and_the_user() -> None:
    q = R.generate_demo("place_cup", 40.0)
    png = R.render_path(q, "place_cup", fmt="png")
    assert _path_pixels(png) > 100  # the path spheres
    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)
    skin = (np.abs(rgb - np.array([242, 204, 166])) < 30).all(axis=2).sum()
    assert skin > 200  # the user's head
    # markers are cleared after rendering: the scene is left as it was
    assert _path_pixels(R.render_path(q[:2], "place_cup", fmt="png")) < _path_pixels(png)


def test_preview_refuses_unknown_format() -> None:
    with pytest.raises(ValueError, match="unknown preview format 'avi'"):
        R.render_path(R.generate_demo("place_cup", 30.0), "place_cup", fmt="avi")
