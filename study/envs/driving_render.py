"""Headless animations of driving trajectories (GIF, MP4 or WebM bytes a browser can show).

The scene is drawn directly with Pillow in a fixed palette (highway-env's look: grey road, white
markings, the auto car green, the other car blue), which is much faster than stepping highway-env's
pygame viewer and needs no display. The camera follows the auto car; road markings are fixed to the
world, so motion is visible. Frames are sampled at ``fps`` from the trajectory played ``speedup``
times faster than real time (positions linearly interpolated), so decoded trajectories of any length
or time step render alike. An optional head-up display shows the task, the time, the auto car's speed
(km/h) and the bumper distance (ft) at that moment.
"""

from __future__ import annotations

import io
import subprocess
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from study.envs.driving_scene import (
    FT_TO_M,
    HEADINGS_RAD,
    KMH_TO_MS,
    LANE_WIDTH_M,
    bumper_distance_m,
    car_boxes,
    check_dt,
    check_states,
    check_task,
)

FORMATS = ("gif", "mp4", "webm")
_VIDEO_CODECS = {
    "mp4": ("libx264", ["-preset", "veryfast", "-tune", "animation", "-crf", "26", "-threads", "1",
                        "-movflags", "+faststart"]),
    "webm": ("libvpx", ["-deadline", "realtime", "-cpu-used", "16", "-b:v", "500k",
                        "-auto-alt-ref", "0", "-lag-in-frames", "0", "-threads", "1"]),
}
MAX_FRAMES = 600

# palette indices
GRASS, ROAD, LINE, AUTO, OTHER, TEXT, OUTLINE = range(7)
_PALETTE = [(96, 140, 80), (100, 100, 100), (240, 240, 240), (50, 200, 0), (100, 200, 255),
            (255, 255, 255), (20, 20, 20)]

# Road layout (m), consistent with driving_sim: highway lanes at y = 0 and 4 (two lanes along x);
# intersection: north-south lanes at x = 0 and -4, east-west lanes at y = 0 and 4.
_HW_ROAD_Y = (-LANE_WIDTH_M / 2, 1.5 * LANE_WIDTH_M)
_IX_ROAD_X = (-1.5 * LANE_WIDTH_M, LANE_WIDTH_M / 2)
_IX_ROAD_Y = (-LANE_WIDTH_M / 2, 1.5 * LANE_WIDTH_M)
_DASH_M, _DASH_PERIOD_M = 3.0, 9.0


@lru_cache(maxsize=1)
def _font() -> ImageFont.ImageFont:
    """Pillow's built-in bitmap font: ~100x faster to draw than the default FreeType one."""
    return ImageFont.load_default_imagefont()


def _palette_image(size: tuple[int, int]) -> Image.Image:
    img = Image.new("P", size, GRASS)
    flat = [c for rgb in _PALETTE for c in rgb]
    img.putpalette(flat + [0] * (768 - len(flat)))
    return img


class _Camera:
    """World (m) to pixel transform centred on ``centre`` at ``scale`` px/m, y pointing up."""

    def __init__(self, centre: np.ndarray, scale: float, size: tuple[int, int]) -> None:
        self.cx, self.cy = float(centre[0]), float(centre[1])
        self.scale, self.w, self.h = scale, size[0], size[1]

    def px(self, x: float, y: float) -> tuple[float, float]:
        return (self.w / 2 + (x - self.cx) * self.scale, self.h / 2 - (y - self.cy) * self.scale)

    def rect(self, x0: float, y0: float, x1: float, y1: float) -> list[float]:
        (a, b), (c, d) = self.px(x0, y1), self.px(x1, y0)
        return [a, b, c, d]

    def span(self, axis: int) -> tuple[float, float]:
        half = (self.w if axis == 0 else self.h) / 2 / self.scale
        c = self.cx if axis == 0 else self.cy
        return c - half, c + half


def _dashes(lo: float, hi: float):
    start = np.floor(lo / _DASH_PERIOD_M) * _DASH_PERIOD_M
    for a in np.arange(start, hi + _DASH_PERIOD_M, _DASH_PERIOD_M):
        yield a, a + _DASH_M


def _draw_highway(d: ImageDraw.ImageDraw, cam: _Camera) -> None:
    x0, x1 = cam.span(0)
    y_lo, y_hi = _HW_ROAD_Y
    d.rectangle(cam.rect(x0 - 1, y_lo, x1 + 1, y_hi), fill=ROAD)
    for y in (y_lo, y_hi):
        d.line([cam.px(x0 - 1, y), cam.px(x1 + 1, y)], fill=LINE, width=2)
    mid = (y_lo + y_hi) / 2
    for a, b in _dashes(x0, x1):
        d.line([cam.px(a, mid), cam.px(b, mid)], fill=LINE, width=1)


def _draw_intersection(d: ImageDraw.ImageDraw, cam: _Camera) -> None:
    (x0, x1), (y0, y1) = cam.span(0), cam.span(1)
    (vx0, vx1), (hy0, hy1) = _IX_ROAD_X, _IX_ROAD_Y
    d.rectangle(cam.rect(vx0, y0 - 1, vx1, y1 + 1), fill=ROAD)
    d.rectangle(cam.rect(x0 - 1, hy0, x1 + 1, hy1), fill=ROAD)
    # edge lines outside the crossing box, dashed centre lines outside it too
    for x in (vx0, vx1):
        for ya, yb in ((y0 - 1, hy0), (hy1, y1 + 1)):
            if ya < yb:
                d.line([cam.px(x, ya), cam.px(x, yb)], fill=LINE, width=2)
    for y in (hy0, hy1):
        for xa, xb in ((x0 - 1, vx0), (vx1, x1 + 1)):
            if xa < xb:
                d.line([cam.px(xa, y), cam.px(xb, y)], fill=LINE, width=2)
    vmid, hmid = (vx0 + vx1) / 2, (hy0 + hy1) / 2
    for a, b in _dashes(y0, y1):
        if b < hy0 or a > hy1:
            d.line([cam.px(vmid, a), cam.px(vmid, b)], fill=LINE, width=1)
    for a, b in _dashes(x0, x1):
        if b < vx0 or a > vx1:
            d.line([cam.px(a, hmid), cam.px(b, hmid)], fill=LINE, width=1)


CAMERA_MARGIN_M = 4.0  # a car's centre is kept this far inside the picture's edge


def _follow(own: float, other: float, preferred: float, half: float, margin: float = CAMERA_MARGIN_M) -> float:
    """The camera's centre along one axis: `preferred`, moved just enough to keep both cars in the
    picture (`half`: half its extent, m), or when they are too far apart for that, the car
    driven by the style (`own`) alone."""
    lo, hi = max(own, other) - half + margin, min(own, other) + half - margin
    if lo > hi:  # both cannot be shown: the style's car stays in the picture
        lo, hi = own - half + margin, own + half - margin
    return float(min(max(preferred, lo), hi))


def _frame_states(states: np.ndarray, dt: float, fps: float, speedup: float) -> np.ndarray:
    """States at the animation's frame times (linear interpolation), at most MAX_FRAMES."""
    t = np.arange(states.shape[0]) * dt
    n = int(np.floor(t[-1] * fps / speedup)) + 1
    n = max(2, min(n, MAX_FRAMES))
    tf = np.linspace(0.0, t[-1], n)
    return np.stack([np.interp(tf, t, states[:, j]) for j in range(4)], axis=1), tf


def _draw_frames(
    states: np.ndarray, dt: float, task: str, size: tuple[int, int], fps: float, speedup: float,
    hud: bool,
) -> list[Image.Image]:
    fs, tf = _frame_states(states, dt, fps, speedup)
    scale = size[1] / 60.0  # 60 m of road visible vertically
    # instantaneous speed (km/h) and bumper distance (ft) at each frame, for the head-up display
    t = np.arange(states.shape[0]) * dt
    v = np.linalg.norm(np.diff(states[:, 0:2], axis=0), axis=1) / dt / KMH_TO_MS
    speed = np.interp(tf, t[:-1] + dt / 2, v)
    gap = bumper_distance_m(fs, task) / FT_TO_M
    h_auto, h_other = HEADINGS_RAD[task]
    auto_box, other_box = car_boxes(fs[:, 0:2], h_auto), car_boxes(fs[:, 2:4], h_other)
    base = _palette_image(size)
    frames = []
    for k in range(fs.shape[0]):
        half_w, half_h = size[0] / scale / 2, size[1] / scale / 2
        if task == "highway":
            centre = np.array([_follow(fs[k, 0], fs[k, 2], fs[k, 0] + 0.25 * size[0] / scale, half_w),
                               np.mean(_HW_ROAD_Y)])
        else:
            centre = np.array([_follow(fs[k, 0], fs[k, 2], np.mean(_IX_ROAD_X), half_w),
                               _follow(fs[k, 1], fs[k, 3], fs[k, 1] + 0.2 * size[1] / scale, half_h)])
        cam = _Camera(centre, scale, size)
        img = base.copy()
        d = ImageDraw.Draw(img)
        (_draw_highway if task == "highway" else _draw_intersection)(d, cam)
        for box, colour in ((other_box[k], OTHER), (auto_box[k], AUTO)):
            d.rectangle(cam.rect(*box), fill=colour, outline=OUTLINE)
        if hud:
            d.rectangle([0, 0, size[0], 14], fill=OUTLINE)
            d.text((4, 2), f"{task}  t={tf[k]:4.1f} s  speed {speed[k]:5.1f} km/h  gap {gap[k]:5.1f} ft",
                   fill=TEXT, font=_font())
        frames.append(img)
    return frames


def _encode_gif(frames: list[Image.Image], fps: float) -> bytes:
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:],
                   duration=int(round(1000 / fps)), loop=0, optimize=False)
    return buf.getvalue()


def _encode_video(frames: list[Image.Image], fps: float, fmt: str) -> bytes:
    import imageio_ffmpeg

    # one thread each: on a busy machine extra encoder threads cost more than they save
    codec, extra = _VIDEO_CODECS[fmt]
    size = frames[0].size
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"clip.{fmt}"
        writer = imageio_ffmpeg.write_frames(str(path), size, fps=fps, codec=codec, quality=None,
                                             macro_block_size=2, output_params=extra)
        try:
            writer.send(None)
            for f in frames:
                writer.send(np.ascontiguousarray(np.asarray(f.convert("RGB"))))
        except (OSError, subprocess.SubprocessError) as exc:  # pragma: no cover - ffmpeg failure
            raise RuntimeError(f"ffmpeg could not encode the {fmt} clip: {exc}") from exc
        finally:
            writer.close()
        return path.read_bytes()


def render_trajectory(
    states: np.ndarray,
    task: str,
    dt: float,
    fmt: str = "gif",
    *,
    size: tuple[int, int] = (480, 240),
    fps: float = 10.0,
    speedup: float = 2.0,
    hud: bool = True,
) -> bytes:
    """Animate a (T, 4) driving trajectory and return the encoded clip.

    ``fmt`` is ``"gif"``, ``"mp4"`` (H.264) or ``"webm"`` (VP8); ``size`` is (width, height) px
    (even numbers for video); the clip plays ``speedup`` times faster than real time at ``fps``
    frames per second (at most 600 frames). Bad states, task, dt or options raise ``ValueError``.
    """
    check_task(task)
    dt = check_dt(dt)
    arr = check_states(states, dt)
    if fmt not in FORMATS:
        raise ValueError(f"unknown animation format {fmt!r}; expected one of {list(FORMATS)}")
    try:
        w, h = (int(size[0]), int(size[1])) if len(size) == 2 else (0, 0)
    except (TypeError, ValueError):
        w, h = 0, 0
    if not (64 <= w <= 1920 and 64 <= h <= 1080) or (fmt != "gif" and (w % 2 or h % 2)):
        raise ValueError(f"size must be (width, height) within 64x64-1920x1080 px "
                         f"(even for video), got {size!r}")
    for name, value in (("fps", fps), ("speedup", speedup)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number, got {value!r}")
    frames = _draw_frames(arr, dt, task, (w, h), float(fps), float(speedup), hud)
    if fmt == "gif":
        return _encode_gif(frames, float(fps))
    return _encode_video(frames, float(fps), fmt)
