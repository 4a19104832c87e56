"""The experimenter password: from `PECAN_STUDY_ADMIN_PASSWORD` or Streamlit secrets
(`admin_password`); if neither is set, generated at first start, printed once on the terminal,
and only its bcrypt hash kept (default `data/admin_password.hash`, override with
`PECAN_STUDY_ADMIN_HASH_FILE`)."""

from __future__ import annotations

import hmac
import os
import secrets
from pathlib import Path
from typing import Optional

import bcrypt

ROOT = Path(__file__).resolve().parents[2]


def hash_path() -> Path:
    return Path(os.environ.get("PECAN_STUDY_ADMIN_HASH_FILE", ROOT / "data" / "admin_password.hash"))


def configured_password() -> Optional[str]:
    """The password set by the environment or Streamlit secrets, if any."""
    env = os.environ.get("PECAN_STUDY_ADMIN_PASSWORD")
    if env:
        return env
    try:
        import streamlit as st

        value = st.secrets.get("admin_password")  # raises when there is no secrets file
        return str(value) if value else None
    except Exception:
        return None


def ensure_password(echo=print) -> Optional[str]:
    """Make sure a password exists. Returns (and echoes once) a newly generated one, else None."""
    if configured_password() or hash_path().is_file():
        return None
    password = secrets.token_urlsafe(12)
    path = hash_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(bcrypt.hashpw(password.encode(), bcrypt.gensalt()))
    echo(f"\n  Experimenter console password (shown once; only its hash is stored in {path}):\n\n      {password}\n")
    return password


def check_password(candidate: str) -> bool:
    """Whether `candidate` is the experimenter password."""
    if not candidate:
        return False
    configured = configured_password()
    if configured:
        return hmac.compare_digest(candidate.encode(), configured.encode())
    path = hash_path()
    if not path.is_file():
        return False
    return bcrypt.checkpw(candidate.encode(), path.read_bytes().strip())


if __name__ == "__main__":  # scripts/run_app.sh calls this before starting the server
    ensure_password()
