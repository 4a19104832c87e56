"""Participant links `<base>/?token=<token>` and anonymous study links
`<base>/?study=<id>&join=<key>`, the base from `PECAN_STUDY_BASE_URL`.

No Streamlit here: the CLI (`pecan-study participants add|list`) prints the same links as the
console.
"""

from __future__ import annotations

import os
from typing import Optional
from urllib.parse import urlencode

BASE_URL_ENV = "PECAN_STUDY_BASE_URL"
DEFAULT_BASE_URL = "http://localhost:8501"


def base_url() -> str:
    """The app's public address: `$PECAN_STUDY_BASE_URL`, else http://localhost:8501 (`make app`)."""
    return (os.environ.get(BASE_URL_ENV) or DEFAULT_BASE_URL).strip()


def participant_link(token: str, base: Optional[str] = None) -> str:
    """The participant's URL, e.g. "http://localhost:8501/?token=abc" (ValueError without a token)."""
    if not token:
        raise ValueError("this participant has no token (deleted, or registered before tokens existed)")
    root = (base if base is not None else base_url()).split("?")[0].rstrip("/")
    return f"{root}/?token={token}"


def study_link(study_id: str, join_key: str, base: Optional[str] = None) -> str:
    """A study's anonymous link, e.g. "http://localhost:8501/?study=driving&join=KEY": opening it
    registers a new participant (`db.enrollment.join_study`); for online panels."""
    if not study_id or not join_key:
        raise ValueError("a study link needs the study id and its join key")
    root = (base if base is not None else base_url()).split("?")[0].rstrip("/")
    return f"{root}/?{urlencode({'study': study_id, 'join': join_key})}"
