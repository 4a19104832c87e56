"""In-process rate limits for the app's two doors (no Streamlit, no database: pure bookkeeping).

- `Throttle`: failures per client with a growing delay and a lockout, for the console login.
  The first `free` failures cost nothing (a typo must not lock the experimenter out); after that
  the client must wait `base_s * 2**(n - free - 1)` seconds (at most `max_delay_s`) before the next
  try, and the `lockout_after`-th failure locks it out for `lockout_s`. A success clears it.
- `VisitCounter`: bad-token visits per client in a sliding window, counted for one aggregate log
  row per `flush_s` instead of one row per visit; a client over `per_window` visits in `window_s`
  is refused before any database lookup.

A client is whatever key the caller passes (the app uses the browser's IP address). State lives
in this process only (a restart forgets it) and is bounded: at most `max_clients` clients are
remembered, the least recently seen are forgotten first. All methods are thread-safe (Streamlit
runs each browser session in its own thread). Times come from `clock` (monotonic seconds).
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass, field

Clock = Callable[[], float]


@dataclass
class _Record:
    failures: int = 0
    next_try: float = 0.0  # monotonic time before which a try is refused
    locked_until: float = 0.0


class Throttle:
    """Per-client failure counting with a growing delay and a lockout (see the module doc)."""

    def __init__(self, *, free: int = 3, base_s: float = 1.0, max_delay_s: float = 60.0,
                 lockout_after: int = 10, lockout_s: float = 900.0, max_clients: int = 10_000,
                 clock: Clock = time.monotonic) -> None:
        if not 0 <= free < lockout_after:
            raise ValueError(f"need 0 <= free < lockout_after, got {free} and {lockout_after}")
        self.free, self.base_s, self.max_delay_s = free, base_s, max_delay_s
        self.lockout_after, self.lockout_s = lockout_after, lockout_s
        self.max_clients, self.clock = max_clients, clock
        self._records: OrderedDict[str, _Record] = OrderedDict()
        self._lock = threading.Lock()

    def delay_after(self, failures: int) -> float:
        """Seconds a client must wait after its `failures`-th consecutive failure."""
        if failures >= self.lockout_after:
            return self.lockout_s
        if failures <= self.free:
            return 0.0
        return min(self.max_delay_s, self.base_s * 2.0 ** (failures - self.free - 1))

    def wait_s(self, client: str) -> float:
        """Seconds before `client` may try again (0: now)."""
        with self._lock:
            rec = self._records.get(client)
            if rec is None:
                return 0.0
            return max(0.0, max(rec.next_try, rec.locked_until) - self.clock())

    def locked(self, client: str) -> bool:
        """Whether `client` is locked out right now."""
        with self._lock:
            rec = self._records.get(client)
            return rec is not None and rec.locked_until > self.clock()

    def failure(self, client: str) -> bool:
        """Count a failed try; True when this failure locks the client out."""
        with self._lock:
            now = self.clock()
            rec = self._records.pop(client, None) or _Record()
            if rec.locked_until and rec.locked_until <= now:
                rec = _Record()  # a served lockout starts the count again
            rec.failures += 1
            rec.next_try = now + self.delay_after(rec.failures)
            locks = rec.failures == self.lockout_after
            if locks:
                rec.locked_until = now + self.lockout_s
            self._records[client] = rec
            while len(self._records) > self.max_clients:
                self._records.popitem(last=False)
            return locks

    def failures(self, client: str) -> int:
        """Consecutive failures of `client` so far."""
        with self._lock:
            rec = self._records.get(client)
            return 0 if rec is None else rec.failures

    def success(self, client: str) -> None:
        """Forget `client`'s failures."""
        with self._lock:
            self._records.pop(client, None)

    def reset(self) -> None:
        """Forget every client (tests)."""
        with self._lock:
            self._records.clear()


@dataclass
class VisitSummary:
    """What happened since the previous summary: visits, distinct clients, visits refused."""

    visits: int
    clients: int
    refused: int
    seconds: float


@dataclass
class _Window:
    times: deque = field(default_factory=deque)


class VisitCounter:
    """Bad-token visits: a per-client sliding-window limit and counts for aggregate logging."""

    def __init__(self, *, per_window: int = 10, window_s: float = 60.0, flush_s: float = 60.0,
                 max_clients: int = 10_000, clock: Clock = time.monotonic) -> None:
        self.per_window, self.window_s, self.flush_s = per_window, window_s, flush_s
        self.max_clients, self.clock = max_clients, clock
        self._windows: OrderedDict[str, _Window] = OrderedDict()
        self._lock = threading.Lock()
        self._since = clock()
        self._visits = self._refused = 0
        self._clients: set[str] = set()

    def allowed(self, client: str) -> bool:
        """Whether `client` may make another token lookup now (does not count a visit)."""
        with self._lock:
            win = self._windows.get(client)
            if win is None:
                return True
            self._expire(win, self.clock())
            return len(win.times) < self.per_window

    def visit(self, client: str, refused: bool = False) -> None:
        """Count one bad-token visit of `client` (`refused`: it was over its limit)."""
        with self._lock:
            now = self.clock()
            win = self._windows.pop(client, None) or _Window()
            self._expire(win, now)
            win.times.append(now)
            while len(win.times) > self.per_window + 1:  # no need to remember more
                win.times.popleft()
            self._windows[client] = win
            while len(self._windows) > self.max_clients:
                self._windows.popitem(last=False)
            self._visits += 1
            self._refused += int(refused)
            if len(self._clients) < self.max_clients:
                self._clients.add(client)

    def take_summary(self, force: bool = False) -> VisitSummary | None:
        """The counts since the last summary once `flush_s` has passed (or `force`), then reset;
        None when it is not time yet or nothing happened."""
        with self._lock:
            now = self.clock()
            if not self._visits or (not force and now - self._since < self.flush_s):
                return None
            out = VisitSummary(self._visits, len(self._clients), self._refused, now - self._since)
            self._since, self._visits, self._refused = now, 0, 0
            self._clients = set()
            return out

    def reset(self) -> None:
        """Forget everything (tests)."""
        with self._lock:
            self._windows.clear()
            self._since, self._visits, self._refused = self.clock(), 0, 0
            self._clients = set()

    def _expire(self, win: _Window, now: float) -> None:
        while win.times and win.times[0] <= now - self.window_s:
            win.times.popleft()
