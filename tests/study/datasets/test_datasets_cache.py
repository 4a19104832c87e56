"""The data-set cache rule, one definition (`study.datasets.npzfile.read_cache`/`load_or_build`):
reuse a readable file made by the current generator with the seed asked for, else rebuild."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import pytest

from study.datasets import npzfile


@dataclass(frozen=True)
class Fake:
    seed: int
    generator_version: str


def _load(path: Path) -> Fake:
    text = path.read_text()
    if "," not in text:
        raise ValueError(f"{path}: not a fake data set")
    seed, version = text.split(",")
    return Fake(int(seed), version)


def _save(ds: Fake, path: Path) -> Path:
    path.write_text(f"{ds.seed},{ds.generator_version}")
    return path


def test_read_cache_says_why_a_file_is_not_reused(tmp_path: Path) -> None:
    path = tmp_path / "d.npz"
    assert npzfile.read_cache(path, _load, 0, "2") == (None, "")  # no file: nothing to say
    _save(Fake(0, "2"), path)
    assert npzfile.read_cache(path, _load, 0, "2") == (Fake(0, "2"), "")
    assert npzfile.read_cache(path, _load, 3, "2") == (
        None, f"{path} was made by generator 2 with seed 0 (now 2, seed 3)")
    assert npzfile.read_cache(path, _load, 0, "3")[1].endswith("(now 3, seed 0)")
    path.write_text("garbage")
    assert npzfile.read_cache(path, _load, 0, "2") == (None, f"{path}: not a fake data set")


def test_load_or_build_builds_once_and_logs_the_rebuild(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    path, builds = tmp_path / "d.npz", []

    def build(seed: int) -> Fake:
        builds.append(seed)
        return Fake(seed, "2")

    log = logging.getLogger("test.datasets")
    get = lambda seed: npzfile.load_or_build(path, _load, lambda: build(seed), _save, seed, "2", log)  # noqa: E731
    assert get(0) == Fake(0, "2") and get(0) == Fake(0, "2") and builds == [0]
    with caplog.at_level(logging.WARNING, logger="test.datasets"):
        assert get(1) == Fake(1, "2") and builds == [0, 1]
    assert [r.getMessage() for r in caplog.records] == [
        f"{path} was made by generator 2 with seed 0 (now 2, seed 1); rebuilding"]
    assert _load(path) == Fake(1, "2")
