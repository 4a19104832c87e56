"""`PecanConfig`'s groups: at most 15 top-level fields, every setting described, flat names kept,
and the flat form of files written before the groups read as the same config (issue 32 item 4)."""

from __future__ import annotations

import dataclasses
import json

import pytest

from pecan.config import (
    GROUPS, PAPER_LOSSES, RETIRED, Additions, LossSettings, ModelSettings, Optimisation, PecanConfig,
    canonical_dict,
)

# A config as checkpoints and sidecars stored it before the groups (the flat field list of the
# commit before them, at its defaults, for 3 tasks and 1 style dimension, max_steps 200).
OLD_FLAT = {
    "n_tasks": 3, "style_dim": 1, "seq_len": 30, "representation": "states", "normalization": "step",
    "encoder_input": "features", "whitening_eps": 0.01, "style_normalization": "auto", "group_space": "states",
    "style_centre": "mean", "encoder_hidden": [64, 16], "decoder_hidden": [16, 64], "activation": "relu",
    "task_activations": None, "classifier_init": "corners", "classifier_scale": 8.0, "gumbel_temperature": 1.0,
    "recon_weight": 1.0, "ce_weight": 1.0, "recon_scale": "cluster", "recon_floor": 0.1, "interp_weight": 1.0,
    "interp_samples": 64, "measure_weight": 0.0001, "measure_transfer_weight": 1.0, "measure_samples": 64,
    "measure_every": 1, "use_labels": True, "n_label_classes": None, "lr": 0.003, "batch_size": None,
    "max_steps": 200, "patience": 100, "tolerance": 0.001, "lr_decay": 0.3, "max_lr_drops": 3, "n_restarts": 2,
    "collapse_restarts": 8, "collapse_start": "groups", "group_challenger": True, "num_threads": 1, "loop": "ours",
}
# The same with today's style_normalization default: a config stored with the retired "auto" is
# refused, naming its replacement (test_to_dict_is_grouped_and_from_dict_reads_it_and_the_old_flat_form).
OLD_FLAT_TODAY = {**OLD_FLAT, "style_normalization": "aligned"}


def test_at_most_15_top_level_fields_and_every_setting_has_a_short_description() -> None:
    top = dataclasses.fields(PecanConfig)
    assert len(top) <= 15
    described = list(top) + [f for cls in GROUPS.values() for f in dataclasses.fields(cls)]
    assert len(described) == len(top) + 34  # every setting of the old flat config but the two removed
    for f in described:
        doc = f.metadata.get("doc", "")
        assert doc.strip() and len(doc) <= 2 * 100, f"{f.name}: {doc!r}"  # one or two lines
    assert {f.name for f in top if f.name in GROUPS} == set(GROUPS)
    assert "max_steps" in PecanConfig.describe() and "recon_weight" in PecanConfig.describe()


def test_flat_keywords_build_the_groups_and_flat_names_read_and_replace() -> None:
    cfg = PecanConfig(n_tasks=2, style_dim=2, max_steps=5, interp_weight=0.0, seq_len=20, recon_weight=0.5)
    assert cfg.optim == Optimisation(max_steps=5) and cfg.additions == Additions(interp_weight=0.0)
    assert cfg.model == ModelSettings(seq_len=20) and cfg.losses == LossSettings(recon_weight=0.5)
    assert (cfg.max_steps, cfg.interp_weight, cfg.seq_len) == (5, 0.0, 20)
    again = cfg.replace(max_steps=50, use_labels=False)
    assert (again.max_steps, again.use_labels, again.seq_len, cfg.max_steps) == (50, False, 20, 5)
    assert dataclasses.replace(cfg, lr=1e-2).lr == 1e-2 and dataclasses.replace(cfg, lr=1e-2).max_steps == 5
    # a whole group, overridden by flat names given with it
    whole = PecanConfig(n_tasks=2, style_dim=2, optim=Optimisation(lr=1e-2, max_steps=9), max_steps=7)
    assert (whole.lr, whole.max_steps) == (1e-2, 7)
    assert cfg.replace(model=ModelSettings(activation="tanh")).activation == "tanh"
    with pytest.raises(AttributeError):
        cfg.max_steps = 3  # type: ignore[misc]
    with pytest.raises(TypeError, match="unexpected setting 'max_step'"):
        PecanConfig(n_tasks=2, style_dim=2, max_step=5)
    with pytest.raises(TypeError, match="optim must be of type Optimisation"):
        PecanConfig(n_tasks=2, style_dim=2, optim={"lr": 1.0})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="max_steps must be >= 1"):
        cfg.replace(max_steps=0)


def test_to_dict_is_grouped_and_from_dict_reads_it_and_the_old_flat_form() -> None:
    cfg = PecanConfig(n_tasks=3, style_dim=1, max_steps=200)
    grouped = cfg.to_dict()
    assert set(grouped) == {f.name for f in dataclasses.fields(PecanConfig)}
    assert grouped["optim"]["max_steps"] == 200 and grouped["model"]["encoder_hidden"] == [64, 16]
    assert json.loads(json.dumps(grouped)) == grouped
    assert PecanConfig.from_dict(grouped) == cfg
    with pytest.raises(ValueError, match="style_normalization='auto' was retired; use style_normalization=.aligned."):
        PecanConfig.from_dict(OLD_FLAT)
    assert PecanConfig.from_dict(OLD_FLAT_TODAY) == cfg
    # what comparisons of recorded configs use: the same for the old file and today's config
    assert canonical_dict(OLD_FLAT_TODAY) == cfg.flat_dict() == canonical_dict(grouped)
    assert canonical_dict({**OLD_FLAT_TODAY, "max_steps": 300}) != cfg.flat_dict()
    without = {k: v for k, v in OLD_FLAT_TODAY.items() if k != "group_space"}  # missing stays missing
    assert "group_space" not in canonical_dict(without) and canonical_dict(without) != cfg.flat_dict()
    for paper in (PecanConfig.paper(2, 2), PecanConfig.paper(3, 1, use_labels=False)):
        assert PecanConfig.from_dict(paper.to_dict()) == paper
        assert PecanConfig.from_dict(paper.flat_dict()) == paper
    assert PecanConfig(n_tasks=2, style_dim=2, **PAPER_LOSSES).recon_scale == "pooled"
    with pytest.raises(ValueError, match=r"unknown PecanConfig fields: \['optim.seq_len'\]"):
        PecanConfig.from_dict({**grouped, "optim": {**grouped["optim"], "seq_len": 30}})
    with pytest.raises(ValueError, match="bogus"):
        PecanConfig.from_dict({**OLD_FLAT_TODAY, "bogus": 1})


@pytest.mark.parametrize("name, value", [("style_centre", "labelled"), ("measure_transfer_weight", 3.0)])
def test_a_removed_option_at_another_value_is_refused_naming_it_and_what_to_do(name, value) -> None:
    assert RETIRED[name] == OLD_FLAT[name]
    with pytest.raises(ValueError, match=rf"{name}={value!r}: retrain; this option was removed.*docs/decisions.md"):
        PecanConfig.from_dict({**OLD_FLAT_TODAY, name: value})
