"""Headless previews of robot joint paths with pybullet's TinyRenderer (CPU, no display).

The flange path is drawn as small magenta spheres (debug lines do not show in TinyRenderer), the
point closest to the user in red, the goal in green; the user is the blue capsule with a head.
"""

from __future__ import annotations

import io

import numpy as np

from study.envs import robot_geometry as geo
from study.envs.robot import as_joint_path, densify, task_spec
from study.envs.robot_scene import SCENE_LOCK, Scene, get_scene

WIDTH, HEIGHT = 320, 240  # px
N_FRAMES = 12  # frames per clip (subsampled from the path)
FRAME_MS = 180  # display time per frame; the last frame is held 3x as long
MAX_MARKERS = 48  # path spheres per clip (the path is subsampled to at most this many)
CAMERA_EYE = (0.0, -0.40, 1.45)  # m, world frame: high above the arm's right, looking down
CAMERA_TARGET = (0.28, 0.0, 0.10)
FORMATS = ("gif", "png")

_HIDDEN = (0.0, 0.0, -5.0)


def _markers(scene: Scene) -> dict[str, list[int]]:
    """Visual-only marker spheres, created once per scene and moved around afterwards."""
    pool = getattr(scene, "_render_markers", None)
    if pool is None:
        p, cid = scene.p, scene.client

        def spheres(n: int, radius: float, rgba) -> list[int]:
            vis = p.createVisualShape(p.GEOM_SPHERE, radius=radius, rgbaColor=rgba,
                                      physicsClientId=cid)
            ids = p.createMultiBody(0, -1, vis, batchPositions=[_HIDDEN] * n, physicsClientId=cid)
            return list(ids) if isinstance(ids, (list, tuple)) else [ids]

        pool = {
            "path": spheres(MAX_MARKERS, 0.013, (0.85, 0.1, 0.85, 1.0)),
            "closest": spheres(1, 0.02, (0.9, 0.1, 0.1, 1.0)),
            "goal": spheres(1, 0.022, (0.1, 0.75, 0.2, 1.0)),
        }
        scene._render_markers = pool
    return pool


def _place(scene: Scene, body: int, pos, quat=(0, 0, 0, 1)) -> None:
    scene.p.resetBasePositionAndOrientation(body, list(pos), list(quat),
                                            physicsClientId=scene.client)


def _camera(scene: Scene, width: int, height: int):
    p = scene.p
    view = p.computeViewMatrix(CAMERA_EYE, CAMERA_TARGET, (0, 0, 1), physicsClientId=scene.client)
    proj = p.computeProjectionMatrixFOV(50, width / height, 0.05, 5.0, physicsClientId=scene.client)
    return view, proj


def _frame(scene: Scene, q: np.ndarray, obj: int, view, proj, width: int, height: int) -> np.ndarray:
    scene.set_q(q)
    pos, quat = scene.ee_pose()
    _place(scene, obj, pos, quat)
    _, _, rgba, _, _ = scene.p.getCameraImage(
        width, height, view, proj, renderer=scene.p.ER_TINY_RENDERER,
        lightDirection=(0.4, -0.6, 1.0), shadow=0, physicsClientId=scene.client,
    )
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]


def _encode(frames: list[np.ndarray], fmt: str) -> bytes:
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    buf = io.BytesIO()
    if fmt == "png":
        images[-1].save(buf, format="PNG")
    else:
        durations = [FRAME_MS] * (len(images) - 1) + [FRAME_MS * 3]
        images[0].save(buf, format="GIF", save_all=True, append_images=images[1:],
                       duration=durations, loop=0, optimize=False)
    return buf.getvalue()


def render_path(joint_path, task: str, fmt: str = "gif", width: int = WIDTH,
                height: int = HEIGHT, n_frames: int = N_FRAMES) -> bytes:
    """Animate the arm along `joint_path` (T, 6) rad in `task`; GIF bytes (or the final frame as
    PNG with fmt="png"). The whole flange path, its point closest to the user and the goal are
    drawn as spheres; the task's object rides in the gripper."""
    spec = task_spec(task)
    if fmt not in FORMATS:
        raise ValueError(f"unknown preview format {fmt!r}; expected one of {', '.join(FORMATS)}")
    if not (16 <= width <= 1280 and 16 <= height <= 960 and 1 <= n_frames <= 120):
        raise ValueError("preview size must be 16..1280 x 16..960 px with 1..120 frames")
    q = as_joint_path(joint_path)
    with SCENE_LOCK:
        scene = get_scene()
        markers = _markers(scene)
        dense = scene.fk(densify(q))
        closest = dense[int(np.argmin(geo.distance_to_user(dense)))]
        shown = dense[np.unique(np.linspace(0, len(dense) - 1, MAX_MARKERS).round().astype(int))]
        try:
            for k, body in enumerate(markers["path"]):
                _place(scene, body, shown[k] if k < len(shown) else _HIDDEN)
            _place(scene, markers["closest"][0], closest)
            _place(scene, markers["goal"][0], spec.goal)
            view, proj = _camera(scene, width, height)
            obj = scene.objects[spec.obj]
            picks = np.unique(np.linspace(0, len(q) - 1, min(n_frames, len(q))).round().astype(int))
            if fmt == "png":
                picks = picks[-1:]
            frames = [_frame(scene, q[k], obj, view, proj, width, height) for k in picks]
        finally:
            for body in (*markers["path"], *markers["closest"], *markers["goal"]):
                _place(scene, body, _HIDDEN)
            scene.hide_objects()
    return _encode(frames, fmt)
