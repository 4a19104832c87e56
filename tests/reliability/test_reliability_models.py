"""D4: a checkpoint is bound to its condition (method, study domain, participant or data-set hash,
config, file hash) and loading refuses a mismatch naming both sides (`study.models.loading`)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from pecan import PecanConfig, train_pecan
from pecan.baselines.segma import SegmaConfig
from pecan.config import canonical_dict
from study import models as ms
from study.models import loading, training
from study.models.config import DRIVING_SEED
from study.models.loading import ModelMismatch


@pytest.fixture()
def tiny_robot(tmp_path: Path, monkeypatch) -> Path:
    """Robot models of R01 and R02 prepared by the real `prepare_robot_models`, trained for a few
    steps only (the binding, not the fit, is under test)."""
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path / "models"))
    monkeypatch.setattr(training, "robot_study_config", lambda n: PecanConfig(n_tasks=n, style_dim=1, max_steps=5))
    monkeypatch.setattr(training, "SegmaConfig", lambda **kw: SegmaConfig(max_steps=5, min_steps=1, **kw))
    ms.clear_cache()
    for code in ("R01", "R02"):
        ms.prepare_robot_models(code, tries=1, workers=1)  # in this process: the patches apply
    yield tmp_path / "models" / "robot"
    ms.clear_cache()


def test_prepared_robot_models_record_their_binding_and_load(tiny_robot: Path) -> None:
    meta = json.loads((tiny_robot / "R01" / "meta.json").read_text())
    assert meta["study_domain"] == "robot" and meta["participant"] == "R01" and len(meta["dataset_hash"]) == 64
    assert {m: b["method"] for m, b in meta["models"].items()} == {"pecan": "pecan", "segma": "segma"}
    assert meta["models"]["pecan"]["model_config"]["optim"]["max_steps"] == 5  # the grouped form
    # PECAN trains with the robot's measured-style term, in units of the 2 cm tolerance
    assert meta["style_measure"] == {"pecan": {"measure": "robot flange distance to the user (cm)", "scale": [2.0]}}
    res = ms.load_robot_resources("R01")
    assert set(res.models) == {"pecan", "segma"}


def test_swapped_pecan_and_segma_checkpoints_are_refused(tiny_robot: Path) -> None:
    d = tiny_robot / "R01"
    (d / "pecan.pt").rename(d / "tmp.pt")
    (d / "segma.pt").rename(d / "pecan.pt")
    (d / "tmp.pt").rename(d / "segma.pt")
    with pytest.raises(ModelMismatch, match=r"pecan\.pt holds a 'segma' model but is loaded as the 'pecan' model"):
        ms.load_robot_resources("R01")


def test_another_participants_models_are_refused(tiny_robot: Path) -> None:
    shutil.rmtree(tiny_robot / "R01")
    shutil.copytree(tiny_robot / "R02", tiny_robot / "R01")
    with pytest.raises(ModelMismatch, match=r"participant 'R02', not of 'R01'"):
        ms.load_robot_resources("R01")
    # the same method from another participant, copied over one file: the file hash differs
    shutil.rmtree(tiny_robot / "R01")
    shutil.copytree(tiny_robot / "R02", tiny_robot / "R01")
    meta = json.loads((tiny_robot / "R01" / "meta.json").read_text())
    (tiny_robot / "R01" / "meta.json").write_text(json.dumps({**meta, "participant": "R01"}))
    (tiny_robot / "R01" / "pecan.pt").write_bytes((tiny_robot / "R02" / "segma.pt").read_bytes())
    with pytest.raises(ModelMismatch, match="'segma' model but is loaded as the 'pecan'"):
        ms.load_robot_resources("R01")


def test_robot_meta_without_binding_is_refused_with_a_reason(tiny_robot: Path) -> None:
    path = tiny_robot / "R01" / "meta.json"
    meta = json.loads(path.read_text())
    path.write_text(json.dumps({k: v for k, v in meta.items() if k != "models"}))
    with pytest.raises(ValueError, match="prepare the models again"):
        ms.load_robot_resources("R01")
    path.write_text(json.dumps({**meta, "study_domain": "driving"}))
    with pytest.raises(ModelMismatch, match="'driving' models, not models of the 'robot' study"):
        ms.load_robot_resources("R01")


def _tiny_driving(seed: int):
    rng = np.random.default_rng(seed)
    trajs = rng.normal(size=(8, 12, 4))
    labels = np.array([0, 1, 2, 3, -1, -1, -1, -1])
    return trajs, labels, train_pecan(trajs, labels, PecanConfig(n_tasks=2, style_dim=2, max_steps=5), seed=seed)


def test_another_driving_model_in_driving_pecan_pt_is_refused_not_retrained(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path))
    path = ms.driving_model_path()
    trajs, labels, model = _tiny_driving(0)
    model.save(path)
    meta = {**training.model_binding(model, path), "study_domain": "driving",
            "dataset_hash": training.dataset_hash(trajs, labels)}
    ms.driving_model_path().with_suffix(".json").write_text(json.dumps(meta))
    assert loading._load_driving(path)[1].method == "pecan"  # the bound checkpoint loads
    _, _, other = _tiny_driving(1)  # another driving PECAN, same config, other weights
    other.save(path)
    calls = []
    monkeypatch.setattr(loading, "ensure_driving_model", lambda progress=None, force=False: calls.append(force) or path)
    with pytest.raises(ModelMismatch, match=r"driving_pecan\.pt is not the checkpoint .*driving_pecan\.json was written for"):
        ms.load_driving_resources()
    assert calls == [False]  # refused, not silently retrained over
    ms.driving_model_path().with_suffix(".json").write_text(json.dumps({**meta, "method": "segma"}))
    with pytest.raises(ModelMismatch, match="holds a 'pecan' model but is loaded as the 'pecan' model .*records 'segma'"):
        ms.load_driving_resources()


@pytest.mark.slow
def test_driving_model_trained_by_the_study_loads_and_a_swap_is_refused(tmp_path: Path, monkeypatch) -> None:
    """End to end: `ensure_driving_model` writes a sidecar that `load_driving_resources` accepts
    (a few training steps), and copying another model over the checkpoint is refused."""
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path))
    monkeypatch.setattr(training, "driving_study_config",
                        lambda n: PecanConfig(n_tasks=n, style_dim=2, max_steps=5))
    monkeypatch.setattr(training, "task_index_from", lambda *_: {"highway": 0, "intersection": 1})  # 5 steps do not separate tasks
    res = ms.load_driving_resources()
    assert set(res.models) == {"pecan"}
    meta = json.loads(ms.driving_model_path().with_suffix(".json").read_text())
    assert meta["study_domain"] == "driving" and meta["method"] == "pecan" and len(meta["dataset_hash"]) == 64
    # 5 steps never meet the quality floors: the one training is kept as it is, with its figures
    # and the console's warnings recorded (issue 32 item 5: no selection on decoded quality)
    assert meta["seed"] == DRIVING_SEED and "seeds_tried" not in meta
    assert meta["decoded_quality"]["warnings"]
    _, _, other = _tiny_driving(3)
    other.save(ms.driving_model_path())
    with pytest.raises(ModelMismatch, match="driving_pecan.pt"):
        ms.load_driving_resources()


def test_a_sidecar_written_before_a_setting_existed_still_loads_and_a_changed_one_is_refused(tiny_robot: Path) -> None:
    # participants' models prepared before `measure_weight` existed: their sidecars lack it (the
    # checkpoint loader fills it in), which is no mismatch; a recorded setting that differs is one.
    # Such sidecars hold the flat config of before the groups, with the removed options at the
    # value they had (dropped when compared).
    path = tiny_robot / "R01" / "meta.json"
    meta = json.loads(path.read_text())
    flat = canonical_dict(meta["models"]["pecan"]["model_config"])
    meta["models"]["pecan"]["model_config"] = {**flat, "style_centre": "mean", "measure_transfer_weight": 1.0}
    for key in ("measure_weight", "measure_samples"):
        del meta["models"]["pecan"]["model_config"][key]
    path.write_text(json.dumps(meta))
    ms.clear_cache()
    assert set(ms.load_robot_resources("R01").models) == {"pecan", "segma"}
    meta["models"]["pecan"]["model_config"]["max_steps"] = 6
    path.write_text(json.dumps(meta))
    ms.clear_cache()
    with pytest.raises(ModelMismatch, match=r"another config than .* \(differs in max_steps\)"):
        ms.load_robot_resources("R01")
