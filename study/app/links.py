"""Participant links `<base>/?token=<token>` and anonymous study links
`<base>/?study=<id>&join=<key>`, the base from `PECAN_STUDY_BASE_URL`, else the app's own port
(`PORT`, as `scripts/run_app.sh` and `make app PORT=...` read it) on localhost.

No Streamlit here: the CLI (`pecan-study participants add|list`) prints the same links as the
console.
"""

from __future__ import annotations

import os
from typing import Optional
from urllib.parse import urlencode

BASE_URL_ENV = "PECAN_STUDY_BASE_URL"
PORT_ENV = "PORT"  # the app's port (scripts/run_app.sh)
DEFAULT_PORT = 8501
DEFAULT_BASE_URL = f"http://localhost:{DEFAULT_PORT}"


def base_url() -> str:
    """The app's public address: `$PECAN_STUDY_BASE_URL`, else http://localhost:$PORT (the port
    `scripts/run_app.sh` serves on; 8501 when PORT is unset or not a port number)."""
    base = (os.environ.get(BASE_URL_ENV) or "").strip()
    if base:
        return base
    port = (os.environ.get(PORT_ENV) or "").strip()
    return f"http://localhost:{port}" if port.isdigit() and 1 <= int(port) <= 65535 else DEFAULT_BASE_URL


def participant_link(token: str, base: Optional[str] = None) -> str:
    """The participant's URL, e.g. "http://localhost:8501/?token=abc" (ValueError without a token)."""
    if not token:
        raise ValueError("this participant has no token (deleted, or registered before tokens existed)")
    root = (base if base is not None else base_url()).split("?")[0].rstrip("/")
    return f"{root}/?token={token}"


def study_link(study_id: str, join_key: str, base: Optional[str] = None) -> str:
    """A study's anonymous link, e.g. "http://localhost:8501/?study=driving&join=KEY": opening it
    registers a new participant (`db.study_links.join_study`); for online panels."""
    if not study_id or not join_key:
        raise ValueError("a study link needs the study id and its join key")
    root = (base if base is not None else base_url()).split("?")[0].rstrip("/")
    return f"{root}/?{urlencode({'study': study_id, 'join': join_key})}"
