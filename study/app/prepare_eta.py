"""The estimate shown with the console's *Prepare models* progress bar (issue 33 item 7).

Training reports a fraction per try (a retried seed starts again), so the time left is taken from
how long the last preparation of the same study domain took on this installation (its
`models_prepared` event keeps the seconds), else from the times measured on a 2-core machine
(TYPICAL_S). The bar itself never goes back.
"""

from __future__ import annotations

from typing import Any, Iterable, Optional

# benchmarks/speed/bench_prepare.py --repeats 2 on 2 idle cores (AMD EPYC, 25 Dec 2026; cold model store,
# data sets cached): driving 12 s, robot 26 s per participant (PECAN and SeGMA side by side). A
# loaded server's own last preparation (the events) replaces these.
TYPICAL_S = {"driving": 12.0, "robot": 26.0}
MIN_MEASURED_S = 5.0  # shorter: models another server had just prepared, not a measurement


def clock(seconds: float) -> str:
    """Seconds as m:ss (e.g. 3:05)."""
    s = max(0, int(round(seconds)))
    return f"{s // 60}:{s % 60:02d}"


def expected_s(domain: str, payloads: Iterable[dict[str, Any]]) -> tuple[Optional[float], str]:
    """(seconds a preparation of `domain` should take, where that comes from): the newest of
    `payloads` (models_prepared events, newest first) for this domain, else TYPICAL_S."""
    for p in payloads:
        seconds = p.get("seconds")
        if p.get("domain") == domain and isinstance(seconds, (int, float)) and seconds >= MIN_MEASURED_S:
            return float(seconds), f"the last one here took {clock(seconds)}"
    typical = TYPICAL_S.get(domain)
    if typical is None:
        return None, "no estimate"
    return typical, f"typically {clock(typical)} on 2 cores"


def bar_text(message: str, elapsed_s: float, expected: tuple[Optional[float], str]) -> str:
    """The bar's caption: the trainer's message, time elapsed, and the estimate of the time left,
    e.g. "training SeGMA (seed 0) · 1:10 elapsed · about 4:50 left (the last one here took 6:00)"."""
    seconds, source = expected
    head = f"{message} · {clock(elapsed_s)} elapsed"
    if seconds is None:
        return head
    left = seconds - elapsed_s
    if left > 0:
        return f"{head} · about {clock(left)} left ({source})"
    return f"{head} · longer than expected ({source})"


class MonotoneBar:
    """A Streamlit progress bar whose value never goes back (a retried seed reports from 0 again)."""

    def __init__(self, bar: Any):
        self.bar, self.value = bar, 0.0

    def update(self, fraction: Optional[float], text: str) -> None:
        if fraction is not None:
            self.value = max(self.value, min(1.0, max(0.0, float(fraction))))
        self.bar.progress(self.value, text=text)
