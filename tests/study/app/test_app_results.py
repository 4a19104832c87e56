"""The result lines: per style dimension the measured value, the target and ✓/✗, from unrounded
values, and a display that never contradicts the verdict (issue 17, item 4)."""

from __future__ import annotations

import pytest

from study.app.results import dimensions_text, display_value, outcome_text
from study.domain import domain
from study.engine import Outcome
from study.engine.scoring import dimension_checks, score_style

DRIVING = domain("driving").with_tolerance((15.0, 5.0))
SPEED, GAP = DRIVING.dims


def test_boundary_value_is_within_and_shown_as_within() -> None:
    # 19.0 ft against 24 ± 5 ft: |19 - 24| = 5 ≤ 5 → within, and "19 ft" says so
    o = score_style("highway", (71.2, 19.0), (70.0, 24.0), (15.0, 5.0))
    assert o.within and dimension_checks(o.style, (70.0, 24.0), (15.0, 5.0)) == (True, True)
    text = dimensions_text(DRIVING, o.style, (70.0, 24.0), (15.0, 5.0))
    assert text == ("max speed **71 km/h** (target 70 ± 15) :green[**✓**] · "
                    "min gap **19 ft** (target 24 ± 5) :green[**✓**]")


def test_value_just_outside_gets_the_decimals_that_show_it_outside() -> None:
    # 18.96 ft is 5.04 ft off: not within; "19 ft" and "19.0 ft" would look within, "18.96 ft" does not
    o = score_style("highway", (71.0, 18.96), (70.0, 24.0), (15.0, 5.0))
    assert not o.within and dimension_checks(o.style, (70.0, 24.0), (15.0, 5.0)) == (True, False)
    assert display_value(GAP, 18.96, 24.0, 5.0, within=False) == "18.96 ft"
    text = outcome_text(DRIVING, o, (70.0, 24.0), (15.0, 5.0))
    assert text.startswith("Highway: max speed **71 km/h** (target 70 ± 15) :green[**✓**]")
    assert text.endswith("min gap **18.96 ft** (target 24 ± 5) :red[**✗**]")


@pytest.mark.parametrize("value, within, shown", [
    (19.4, True, "19 ft"),       # rounding agrees: no extra decimal
    (18.6, False, "18.6 ft"),    # "19 ft" would contradict ✗: one more decimal
    (29.04, False, "29.04 ft"),  # the upper edge: 29.0 would look within
    (29.0, True, "29 ft"),
    (18.9999999, False, "18.9999999 ft"),  # nearer the edge than any allowed decimals: full digits
])
def test_display_never_contradicts_the_verdict(value, within, shown) -> None:
    assert dimension_checks((70.0, value), (70.0, 24.0), (15.0, 5.0))[1] is within
    assert display_value(GAP, value, 24.0, 5.0, within) == shown


def test_robot_line_names_the_distance_to_the_participant() -> None:
    robot = domain("robot").with_tolerance((2.0,))
    o = Outcome(task="place_cup", style=(33.04,), error=2.04, within=False)
    assert outcome_text(robot, o, (31.0,), (2.0,)) == (
        "Place cup: closest to you **33.04 cm** (target 31.0 ± 2) :red[**✗**]")


def test_dimension_checks_reject_mismatched_lengths() -> None:
    with pytest.raises(ValueError, match="differ in length"):
        dimension_checks((70.0,), (70.0, 24.0), (15.0, 5.0))


def test_a_rounded_target_gets_the_decimals_of_the_value() -> None:
    # issue 33: "min gap 17.215633864128595 ft (target 22 ± 5) ✗": the target 22.28 shown as 22, so
    # no rounding of the value could agree with the ✗; value and target now share their decimals
    o = score_style("highway", (70.0, 17.215633864128595), (70.0, 22.28), (15.0, 5.0))
    assert not o.within
    text = dimensions_text(DRIVING, o.style, (70.0, 22.28), (15.0, 5.0))
    assert text.endswith("min gap **17.2 ft** (target 22.3 ± 5) :red[**✗**]"), text
    # far from the edge: the dimension's own decimals for both
    assert dimensions_text(DRIVING, (70.0, 21.4), (70.0, 22.28), (15.0, 5.0)).endswith(
        "min gap **21 ft** (target 22 ± 5) :green[**✓**]")
