"""Shared helpers of the browser tests (Playwright against a real app server): importable as
`study_browser_helpers` (registered by tests/study/conftest.py; the tests are not a package)."""

from __future__ import annotations

import time
import urllib.request
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def wait_for(pred: Callable[[], T], timeout: float = 30.0, what: str = "a condition", poll: float = 0.2) -> T:
    """`pred()`'s first truthy value, polled every `poll` seconds for at most `timeout` seconds
    (the page and the server run on their own; a test waits for what it then checks, never for a
    guessed time); AssertionError naming `what` when it never comes."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = pred()
        if value:
            return value
        time.sleep(poll)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


def healthy(base: str) -> bool:
    """True if the app server at `base` (e.g. "http://127.0.0.1:8501") answers Streamlit's health
    check with "ok"; False while it is not up yet."""
    try:
        return urllib.request.urlopen(f"{base}/_stcore/health", timeout=2).read() == b"ok"
    except OSError:
        return False
