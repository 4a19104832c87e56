"""The pages' driving clips (issue 20's speed): 5 fps GIFs within MAX_CLIP_S, both clips of a click
rendered in one worker call, a refused clip leaving the other shown; the timing marks; the
server setting that keeps Streamlit's full GC off every script run."""

from __future__ import annotations

import io
import json
import tomllib
import types
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from study.app import media, timing, workers
from study.envs.driving import DT_S, generate_trajectory

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def trajectories() -> dict[str, np.ndarray]:
    return {task: generate_trajectory(task, 90.0, 20.0).states for task in ("highway", "intersection")}


@pytest.fixture()
def calls(monkeypatch) -> list[str]:
    """Every `workers.call` the media module makes (run in this thread), by function name."""
    seen: list[str] = []

    def call(fn, *args, **kwargs):
        seen.append(getattr(fn, "__name__", type(fn).__name__))
        return fn(*args, **kwargs)

    monkeypatch.setattr(workers, "call", call)
    monkeypatch.setattr(media, "_cache", {})
    return seen


def _res(render=None) -> types.SimpleNamespace:
    return types.SimpleNamespace(render=render, dt=DT_S)


def test_a_driving_clip_plays_at_clip_fps_within_the_longest_clip(trajectories, calls) -> None:
    for task, states in trajectories.items():
        gif = media.driving_gif(_res(), states, task)
        img = Image.open(io.BytesIO(gif))
        durations = []
        for k in range(img.n_frames):
            img.seek(k)
            durations.append(img.info["duration"])
        assert set(durations) == {200}  # ms: 5 frames per second
        # 44.8 s of driving ~5.7 times faster: every frame shown 0.2 s, the last one included
        assert 7.6 <= sum(durations) / 1000.0 <= media.MAX_CLIP_S
        assert img.size == (480, 240)


def test_both_clips_of_a_click_are_rendered_in_one_worker_call(trajectories, calls) -> None:
    res = _res()
    clips = [(states, task) for task, states in trajectories.items()]
    media.prefetch_driving(res, clips)
    assert calls == ["_render_each"]
    shown = [media.driving_gif(res, states, task) for states, task in clips]
    assert calls == ["_render_each"]  # found in the cache: no second trip to a worker
    from study.envs.driving import render_trajectory

    for (states, task), gif in zip(clips, shown):
        direct = render_trajectory(states, task, DT_S, fmt="gif", hud=False, fps=media.CLIP_FPS,
                                   speedup=media.clip_speedup(len(states), DT_S))
        assert gif == direct
    media.prefetch_driving(res, clips)  # all cached: nothing to do
    assert calls == ["_render_each"]


def test_a_clip_the_renderer_refuses_leaves_the_other_clip_shown(trajectories, calls) -> None:
    def render(states, task, dt):
        if task == "intersection":
            raise ValueError("implausible states")
        return b"GIF89a-" + task.encode()

    res = _res(render)
    media.prefetch_driving(res, [(s, t) for t, s in trajectories.items()])  # never raises
    assert media.driving_gif(res, trajectories["highway"], "highway") == b"GIF89a-highway"
    assert calls == ["_render_each"]
    with pytest.raises(ValueError, match="implausible"):
        media.driving_gif(res, trajectories["intersection"], "intersection")


def test_timing_marks_only_when_asked(tmp_path: Path, monkeypatch) -> None:
    where = tmp_path / "t.jsonl"
    monkeypatch.delenv(timing.ENV, raising=False)
    timing.mark("nothing")
    assert not where.exists() and not timing.enabled()
    monkeypatch.setenv(timing.ENV, str(where))
    timing.begin("tok123")
    sum(i * i for i in range(200_000))  # some CPU in this thread
    timing.mark("clicked", n=2)
    lines = [json.loads(x) for x in where.read_text().splitlines()]
    assert [x["ev"] for x in lines] == ["run_start", "clicked"]
    assert all(x["who"] == "tok123" for x in lines) and lines[1]["n"] == 2
    assert lines[0]["t"] <= lines[1]["t"] and 0.0 <= lines[0]["cpu_ms"] < lines[1]["cpu_ms"]


def test_a_worker_call_is_timed_from_its_start_to_its_end() -> None:
    out, start, end = workers.timed(sorted, [3, 1, 2])
    assert out == [1, 2, 3] and start <= end


def test_the_servers_keep_streamlits_full_gc_off_every_script_run() -> None:
    """Streamlit's default gc.collect() after every run costs ~130 ms of GIL-held CPU with the
    app's heap, on every click of every session (docs/deploy.md, issue 20)."""
    config = tomllib.loads((ROOT / ".streamlit" / "config.toml").read_text())
    assert config["runner"]["postScriptGC"] is False
