"""The browser tests' one wait (`study_browser_helpers.wait_for`), without a browser."""

from __future__ import annotations

import pytest
from study_browser_helpers import wait_for


def test_wait_for_returns_the_first_truthy_value() -> None:
    seen = iter([0, [], None, ["row"], ["later"]])
    assert wait_for(lambda: next(seen), timeout=5, poll=0.001) == ["row"]


def test_wait_for_names_what_never_came() -> None:
    with pytest.raises(AssertionError, match=r"timed out after 0.05 s waiting for the attempt row"):
        wait_for(lambda: False, timeout=0.05, what="the attempt row", poll=0.01)


def test_healthy_is_false_while_no_server_answers() -> None:
    import socket

    from study_browser_helpers import healthy

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert healthy(f"http://127.0.0.1:{port}") is False
