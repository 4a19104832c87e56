"""A robot participant's two models trained side by side in two processes (issue 35 item 4): the
same checkpoints and meta.json as one after the other in this process, and one progress bar."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

import study.models as ms


def _prepare(tmp_path: Path, monkeypatch, name: str, workers: int, progress=None) -> Path:
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path / name))
    ms.clear_cache()
    ms.prepare_robot_models("R05", progress, tries=1, workers=workers, max_steps=5)
    return tmp_path / name / "robot" / "R05"


def test_two_processes_give_the_models_of_one_and_report_progress(tmp_path: Path, monkeypatch) -> None:
    one = _prepare(tmp_path, monkeypatch, "one", workers=1)
    calls: list[tuple[float, str]] = []
    two = _prepare(tmp_path, monkeypatch, "two", workers=2, progress=lambda f, m: calls.append((f, m)))
    for method in ("pecan", "segma"):
        a = torch.load(one / f"{method}.pt", weights_only=True)["state_dict"]
        b = torch.load(two / f"{method}.pt", weights_only=True)["state_dict"]
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), method
    meta_one, meta_two = (json.loads((d / "meta.json").read_text()) for d in (one, two))
    for meta in (meta_one, meta_two):
        meta.pop("prepared_at")
        for binding in meta["models"].values():
            binding.pop("sha256")  # the file's bytes (zip metadata) may differ; its tensors do not
    assert meta_one == meta_two
    fractions = [f for f, _ in calls]
    assert fractions[0] == 0.0 and fractions[-1] == 1.0 and fractions == sorted(fractions)
    assert any("PECAN" in m and "SeGMA" in m for _, m in calls)  # both methods' progress in one line
    ms.clear_cache()


def test_bad_worker_count_is_refused(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path))
    with pytest.raises(ValueError, match="workers must be an integer >= 1"):
        ms.prepare_robot_models("R05", workers=0)
