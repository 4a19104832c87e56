"""The Prepare models estimate (issue 33 item 7): which measurement it uses and how it reads."""

from __future__ import annotations

import pytest

from study.app import prepare_eta as pe


def test_the_newest_measurement_of_the_same_domain_wins() -> None:
    events = [{"domain": "robot", "seconds": 2.0},  # another server had just prepared them: skipped
              {"domain": "driving", "seconds": 150.0}, {"domain": "robot", "seconds": 400.4},
              {"domain": "robot", "seconds": 300.0}, {}]
    assert pe.expected_s("robot", events) == (400.4, "the last one here took 6:40")
    assert pe.expected_s("driving", events) == (150.0, "the last one here took 2:30")
    assert pe.expected_s("robot", []) == (26.0, "typically 0:26 on 2 cores")
    assert pe.expected_s("other", []) == (None, "no estimate")


@pytest.mark.parametrize("elapsed, text", [
    (0.0, "m · 0:00 elapsed · about 3:03 left (typically 3:03 on 2 cores)"),
    (62.6, "m · 1:03 elapsed · about 2:00 left (typically 3:03 on 2 cores)"),
    (200.0, "m · 3:20 elapsed · longer than expected (typically 3:03 on 2 cores)"),
])
def test_bar_text(elapsed: float, text: str, monkeypatch) -> None:
    monkeypatch.setitem(pe.TYPICAL_S, "driving", 183.0)  # the figures below
    assert pe.bar_text("m", elapsed, pe.expected_s("driving", [])) == text
    assert pe.bar_text("m", elapsed, (None, "no estimate")) == text.split(" · about")[0].split(" · longer")[0]


def test_the_bar_never_goes_back() -> None:
    calls = []
    bar = pe.MonotoneBar(type("B", (), {"progress": lambda self, v, text: calls.append(v)})())
    for f in (0.0, 0.6, 0.1, None, 1.4):
        bar.update(f, "t")
    assert calls == [0.0, 0.6, 0.6, 0.6, 1.0]
