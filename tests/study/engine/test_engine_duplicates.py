"""The duplicate-click rule's one definition (`study.engine.duplicates`): which recorded action
a repeated key meets, and when it is the same action."""

from __future__ import annotations

import dataclasses

from db.values import Attempt
from study.engine import duplicates

CLICK = Attempt(kind="click", is_real=True, latent=(0.1, 0.2), action_key="k", target_id=7)


def test_a_click_at_the_same_point_is_the_same_action() -> None:
    assert duplicates.same_action(CLICK, duplicates.asked_latent((0.1, 0.2)))
    assert duplicates.same_action(CLICK, duplicates.asked_latent((0.1 + 5e-10, 0.2 - 5e-10)))
    assert duplicates.same_action(CLICK, {})  # nothing asked: nothing to compare


def test_another_point_kind_or_choice_is_another_views_action() -> None:
    assert not duplicates.same_action(CLICK, duplicates.asked_latent((0.1 + 2e-9, 0.2)))
    assert not duplicates.same_action(CLICK, duplicates.asked_latent((-0.5, 0.7)))
    assert not duplicates.same_action(CLICK, {"kind": "preview"})
    query = dataclasses.replace(CLICK, kind="query", latent=(None, None), query=(3, 5), choice=0)
    assert duplicates.same_action(query, {"choice": 0, "query": (3, 5)})
    assert not duplicates.same_action(query, {"choice": 1})
    assert not duplicates.same_action(query, {"query": (3, 6)})


def test_a_slider_position_compares_its_first_coordinate_and_none_only_with_none() -> None:
    slider = dataclasses.replace(CLICK, kind="slider", latent=(-0.2, None))
    assert duplicates.same_action(slider, duplicates.asked_latent([-0.2]))
    assert not duplicates.same_action(slider, {"latent": (-0.2, 0.0)})
    assert duplicates.asked_latent("not numbers") == {} and duplicates.asked_latent(None) == {}
