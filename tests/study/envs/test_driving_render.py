"""Headless animations of driving trajectories, and the `data driving` command."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from study.envs import driving_render
from study.envs.driving import DT_S, generate_trajectory, render_trajectory


@pytest.fixture(scope="module")
def trajectories() -> dict[str, np.ndarray]:
    return {task: generate_trajectory(task, 100.0, 20.0).states for task in ("highway", "intersection")}


def _frames(gif: bytes, every: int = 1) -> list[np.ndarray]:
    img = Image.open(io.BytesIO(gif))
    out = []
    for k in range(0, img.n_frames, every):
        img.seek(k)
        out.append(np.asarray(img.convert("RGB")))
    return out


def _has_colour(frame: np.ndarray, index: int) -> bool:
    return bool(np.all(frame == driving_render._PALETTE[index], axis=-1).any())


@pytest.mark.parametrize("task", ["highway", "intersection"])
def test_gif_shows_road_and_both_cars(task: str, trajectories) -> None:
    gif = render_trajectory(trajectories[task], task, DT_S)
    assert gif[:6] == b"GIF89a"
    assert Image.open(io.BytesIO(gif)).n_frames == 225  # 44.8 s at 2x speed, 10 fps
    frames = _frames(gif, every=4)
    assert frames[0].shape == (240, 480, 3)
    assert all(_has_colour(f, driving_render.ROAD) for f in frames)
    assert all(_has_colour(f, driving_render.AUTO) for f in frames)
    both = [k for k, f in enumerate(frames) if _has_colour(f, driving_render.OTHER)]
    assert len(both) > 3  # the other car is in view while it matters
    assert not np.array_equal(frames[0], frames[-1])


def test_options_and_short_decoded_trajectories(trajectories) -> None:
    coarse = trajectories["highway"][::8]  # e.g. a decoder's 29 steps
    gif = render_trajectory(coarse, "highway", DT_S * 8, size=(320, 160), fps=5, speedup=4.0, hud=False)
    frames = _frames(gif)
    assert frames[0].shape == (160, 320, 3)
    assert len(frames) == int(44.8 * 5 / 4) + 1


@pytest.mark.parametrize(("fmt", "magic"), [("mp4", b"ftyp"), ("webm", b"\x1aE\xdf\xa3")])
def test_video_formats(fmt: str, magic: bytes, trajectories) -> None:
    clip = render_trajectory(trajectories["intersection"][:60], "intersection", DT_S, fmt=fmt)
    assert magic in clip[:16] and len(clip) > 1000


@pytest.mark.parametrize(
    ("states", "kwargs", "match"),
    [
        (np.full((10, 4), np.nan), {}, "NaN or inf"),
        (np.zeros((10, 5)), {}, r"shape \(T, 4\)"),
        (np.cumsum(np.full((10, 4), 20.0), axis=0), {}, "implausible jump"),
        (np.zeros((10, 4)), {"fmt": "avi"}, "unknown animation format 'avi'"),
        (np.zeros((10, 4)), {"size": (10, 10)}, "size must be"),
        (np.zeros((10, 4)), {"size": (481, 240), "fmt": "mp4"}, "even for video"),
        (np.zeros((10, 4)), {"size": "big"}, "size must be"),
        (np.zeros((10, 4)), {"fps": 0}, "fps must be a positive number"),
        (np.zeros((10, 4)), {"speedup": float("inf")}, "speedup must be a positive number"),
    ],
)
def test_bad_input_gives_a_clear_error(states, kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        render_trajectory(states, "highway", DT_S, **kwargs)


def test_cli_writes_refuses_and_overwrites(tmp_path: Path, monkeypatch) -> None:
    from study.cli import app
    from study.datasets import driving as dd

    traj = generate_trajectory("highway", 40.0, 10.0)
    fake = dd.DrivingDataset(
        states=traj.states[None], commanded=np.array([[40.0, 10.0]]), measured=np.array([[40.0, 10.0]]),
        task_ids=np.array([0]), tasks=("highway", "intersection"), dt=DT_S, seed=4,
    )

    def fake_build(seed: int = 0, progress=None):
        if progress:
            progress(1, 1)
        return fake

    monkeypatch.setattr(dd, "build_driving_dataset", fake_build)
    out = tmp_path / "d.npz"
    runner = CliRunner()
    result = runner.invoke(app, ["data", "driving", "--out", str(out), "--seed", "4"])
    assert result.exit_code == 0, result.output
    assert "wrote" in result.output and dd.load_driving_dataset(out).seed == 4
    result = runner.invoke(app, ["data", "driving", "--out", str(out)])
    assert result.exit_code == 1 and "exists; pass --force" in result.output
    result = runner.invoke(app, ["data", "driving", "--out", str(out), "--force"])
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize("own, other, preferred", [(0.0, 40.0, 30.0), (0.0, -50.0, 30.0), (10.0, 200.0, 40.0)])
def test_camera_keeps_the_other_car_in_the_picture_when_both_fit(own: float, other: float, preferred: float) -> None:
    half, margin = 60.0, driving_render.CAMERA_MARGIN_M
    c = driving_render._follow(own, other, preferred, half)
    assert abs(c - own) <= half - margin + 1e-9  # the style's car is always in the picture
    if abs(other - own) <= 2 * (half - margin):
        assert abs(c - other) <= half - margin + 1e-9  # and the other car whenever both fit
    else:
        assert c == pytest.approx(min(max(preferred, own - half + margin), own + half - margin))


def test_app_clips_last_at_most_8_s() -> None:
    from study.app.media import MAX_CLIP_S, clip_speedup

    states = generate_trajectory("highway", 70.0, 20.0).states  # 45 s of driving
    speedup = clip_speedup(len(states), DT_S)
    gif = render_trajectory(states, "highway", DT_S, hud=False, speedup=speedup)
    img = Image.open(io.BytesIO(gif))
    assert img.n_frames * img.info["duration"] / 1000.0 <= MAX_CLIP_S + 0.1
    assert clip_speedup(11, 0.1) == 2.0  # a short trajectory keeps the renderer's default
