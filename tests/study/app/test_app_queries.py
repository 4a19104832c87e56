"""APReL's answer history in the participant's terms (issue 17, item 9); the page: test_app_pages.py."""

from __future__ import annotations

import pytest
from study.app.page_queries import answer_text
from study.domain import domain

DRIVING = domain("driving")


@pytest.mark.parametrize("a, b, choice, text", [
    ((72.0, 18.0), (60.0, 25.0), 0,
     "you preferred the faster car with the smaller gap (A: 72 km/h, 18 ft) over B (60 km/h, 25 ft)"),
    ((72.0, 18.0), (60.0, 25.0), 1,
     "you preferred the slower car with the larger gap (B: 60 km/h, 25 ft) over A (72 km/h, 18 ft)"),
    ((72.2, 18.0), (71.9, 22.0), 1,  # 72 vs 72 km/h as shown: not called faster or slower
     "you preferred the equally fast car with the larger gap (B: 72 km/h, 22 ft) over A (72 km/h, 18 ft)"),
    ((72.2, 18.1), (71.9, 17.8), 0, "you preferred A (72 km/h, 18 ft) over B (72 km/h, 18 ft), which look alike"),
])
def test_answer_says_what_was_chosen(a, b, choice, text) -> None:
    assert answer_text(DRIVING, a, b, choice) == text


def test_answer_rejects_a_choice_other_than_a_or_b() -> None:
    with pytest.raises(ValueError, match="A \\(0\\) or B \\(1\\)"):
        answer_text(DRIVING, (70.0, 20.0), (60.0, 20.0), 2)

