"""What the console keeps across a reload (issue 33).

- The study and the participant picked: in the address bar (`?study=ID&participant=CODE`; no
  secret: a study id and a pseudonymous code), read back when a new browser session starts.
- The participant links issued in this console login: in this server process's memory, keyed by
  the login's signed cookie (`study.app.console_session`), so a reload of the same login finds
  them; never in the database (it keeps a keyed hash of each token) nor in the address bar. They
  go with the login's expiry, a Log out, or a restart of the server.
"""

from __future__ import annotations

import threading
import time
from typing import Optional, Sequence

import streamlit as st

from study.app import console_session

STUDY_PARAM = "study"
PARTICIPANT_PARAM = "participant"
LOGIN_KEY = "console_login"  # session-state key: the cookie value of this browser's console login
ISSUED_LINKS = "issued_links"  # session-state key: code -> link issued in this browser session

_LINKS: dict[str, dict[str, str]] = {}  # login cookie -> {code: link}
_LOCK = threading.Lock()


def picked_study(studies: Sequence[str]) -> int:
    """Index of the study to preselect: the address bar's `?study=`, else the first."""
    wanted = st.query_params.get(STUDY_PARAM)
    return list(studies).index(wanted) if wanted in studies else 0


def restore_participant(codes: Sequence[str]) -> None:
    """Preselect the address bar's `?participant=` in a browser session that has picked nobody yet."""
    wanted = st.query_params.get(PARTICIPANT_PARAM)
    if "pick" not in st.session_state and wanted in codes:
        st.session_state["pick"] = wanted


def keep_picks(study_id: str, code: Optional[str]) -> None:
    """Write the current picks into the address bar (a reload comes back to them)."""
    if st.query_params.get(STUDY_PARAM) != study_id:
        st.query_params[STUDY_PARAM] = study_id
    if code is None:
        if PARTICIPANT_PARAM in st.query_params:
            del st.query_params[PARTICIPANT_PARAM]
    elif st.query_params.get(PARTICIPANT_PARAM) != code:
        st.query_params[PARTICIPANT_PARAM] = code


def set_login(cookie: Optional[str]) -> None:
    """Remember which console login this browser session is (the cookie issued or presented)."""
    st.session_state[LOGIN_KEY] = cookie


def _expiry(cookie: str) -> float:
    head = cookie.split(".", 1)[0]
    return float(head) if head.isdigit() else 0.0


def remember_link(code: str, link: str) -> None:
    """Keep a just-issued link for this browser session and for reloads of this login."""
    st.session_state.setdefault(ISSUED_LINKS, {})[code] = link
    login = st.session_state.get(LOGIN_KEY)
    if not login:
        return
    now = time.time()
    with _LOCK:
        for old in [c for c in _LINKS if _expiry(c) < now]:
            del _LINKS[old]
        _LINKS.setdefault(login, {})[code] = link


def issued_link(code: str) -> Optional[str]:
    """The link issued for `code` in this browser session or (after a reload) this login."""
    link = st.session_state.get(ISSUED_LINKS, {}).get(code)
    login = st.session_state.get(LOGIN_KEY)
    if link is None and login and console_session.valid(login):
        with _LOCK:
            link = _LINKS.get(login, {}).get(code)
    return link


def forget_link(code: str) -> None:
    """Drop `code`'s link (its participant was deleted)."""
    st.session_state.get(ISSUED_LINKS, {}).pop(code, None)
    login = st.session_state.get(LOGIN_KEY)
    with _LOCK:
        _LINKS.get(login, {}).pop(code, None)


def forget_login() -> None:
    """Log out: the links of this login are forgotten."""
    login = st.session_state.pop(LOGIN_KEY, None)
    with _LOCK:
        _LINKS.pop(login, None)
    st.session_state.pop(ISSUED_LINKS, None)
