"""The console login kept across reloads: a signed cookie, valid for the browser session.

Choice: after a successful login the console sets the cookie `pecan_console` (a session cookie:
no Max-Age, so the browser drops it when it closes; `SameSite=Strict`; `Secure` on https) through
an empty same-origin iframe (`st.iframe`), and every page run reads it from `st.context.cookies`. Its value is
`<expiry>.<nonce>.<signature>`: the expiry (Unix seconds, CONSOLE_SESSION_S = 12 h after the
login), a random nonce (one per login) and HMAC-SHA256 over both and a fingerprint of the
experimenter password (its bcrypt hash or the configured password), keyed by a secret:
`PECAN_STUDY_SESSION_KEY`, else a random key file created 0600 beside the password hash
(`data/console_session.key`; `PECAN_STUDY_SESSION_KEY_FILE`). So a cookie stops working after
12 h, when the password changes, or when the key file is deleted (which logs out every browser).
*Log out* clears it in the browser and revokes it on the server (`revoke`: a `settings` row
`console_logout:<hash of the cookie>` in the database every server shares, deleted once the
cookie has expired), so a copy of the cookie opens nothing either. It opens the console only: it is
never accepted as a participant token. Not HttpOnly (a script sets it): the app renders no
untrusted HTML; an attacker who can run script in the console's page could also use it directly.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import time
from pathlib import Path
from typing import Any, Optional

from study.app import auth

COOKIE = "pecan_console"
CONSOLE_SESSION_S = 12 * 3600
ENV_KEY = "PECAN_STUDY_SESSION_KEY"
ENV_KEY_FILE = "PECAN_STUDY_SESSION_KEY_FILE"


def key_path() -> Path:
    """Where the signing key is kept when `PECAN_STUDY_SESSION_KEY` is not set."""
    return Path(os.environ.get(ENV_KEY_FILE) or auth.hash_path().with_name("console_session.key"))


def signing_key() -> bytes:
    """The secret that signs console cookies (environment, else the key file, created once 0600)."""
    env = os.environ.get(ENV_KEY)
    if env:
        return env.encode()
    path = key_path()
    try:
        return path.read_bytes().strip()
    except FileNotFoundError:
        pass
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:  # another server process made it first
        return path.read_bytes().strip()
    with os.fdopen(fd, "wb") as f:
        f.write(secrets.token_urlsafe(32).encode())
    return path.read_bytes().strip()


def _password_fingerprint() -> bytes:
    """Changes whenever the experimenter password does (so old cookies stop working)."""
    configured = auth.configured_password()
    if configured:
        return hashlib.sha256(b"configured:" + configured.encode()).digest()
    try:
        return hashlib.sha256(b"hash:" + auth.hash_path().read_bytes()).digest()
    except OSError:
        return b"no-password"


def _sign(expiry: int, nonce: str) -> str:
    msg = f"console:{expiry}:{nonce}:".encode() + _password_fingerprint()
    return hmac.new(signing_key(), msg, hashlib.sha256).hexdigest()


def issue(now: Optional[float] = None) -> str:
    """A cookie value for a console login at `now` (Unix seconds; default: the time now)."""
    expiry = int((time.time() if now is None else now) + CONSOLE_SESSION_S)
    nonce = secrets.token_hex(8)
    return f"{expiry}.{nonce}.{_sign(expiry, nonce)}"


def valid(value: object, now: Optional[float] = None) -> bool:
    """Whether `value` is a console cookie this server issued, not expired, for today's password
    (signature and expiry only: `revoked` says whether it was logged out)."""
    if not isinstance(value, str) or value.count(".") != 2 or len(value) > 200:
        return False
    expiry_text, nonce, signature = value.split(".")
    if not expiry_text.isdigit() or not nonce.isalnum():
        return False
    expiry = int(expiry_text)
    if expiry < (time.time() if now is None else now):
        return False
    return hmac.compare_digest(signature, _sign(expiry, nonce))


REVOKED_PREFIX = "console_logout:"  # settings rows of logged-out cookies


def _revocation_name(value: str) -> str:
    return REVOKED_PREFIX + hashlib.sha256(value.encode()).hexdigest()[:40]


def revoke(engine: Any, value: object, now: Optional[float] = None) -> bool:
    """Log `value` out on every server of `engine`'s database: from now on `revoked` is true for
    it. Rows of cookies that have expired meanwhile are deleted. False for a value that is no valid
    cookie (nothing to revoke)."""
    from db.settings import add_pruning

    t = time.time() if now is None else now
    if not valid(value, now=t):
        return False
    name, expiry = _revocation_name(str(value)), str(value).split(".")[0]
    add_pruning(engine, name, expiry, prefix=REVOKED_PREFIX, keep=lambda v: v.isdigit() and int(v) >= t)
    return True


def revoked(engine: Any, value: object) -> bool:
    """Whether `value` was logged out (`revoke`). True also when the database cannot say (the
    console then asks for the password instead of trusting the cookie)."""
    from db.settings import has_setting

    try:
        return has_setting(engine, _revocation_name(str(value)))
    except Exception:  # noqa: BLE001 - fail closed
        return True


def logged_in(engine: Any, value: object, now: Optional[float] = None) -> bool:
    """Whether the cookie `value` opens the console: valid and not logged out."""
    return valid(value, now=now) and not revoked(engine, value)


def cookie_script(value: Optional[str]) -> str:
    """The component's HTML: set the cookie to `value` (None: delete it) for the whole site."""
    if value is None:
        assignment = f"'{COOKIE}=; Max-Age=0; path=/; SameSite=Strict'"
    else:
        if not all(c.isalnum() or c == "." for c in value):
            raise ValueError("a console cookie holds only letters, digits and '.'")
        assignment = (f"'{COOKIE}={value}; path=/; SameSite=Strict' + "
                      "(window.parent.location.protocol === 'https:' ? '; Secure' : '')")
    return f"<script>document.cookie = {assignment};</script>"


def from_browser() -> Optional[str]:
    """The console cookie this browser sent with the page (None outside a browser, e.g. AppTest)."""
    import streamlit as st

    try:
        return st.context.cookies.get(COOKIE)
    except Exception:  # noqa: BLE001 - no request context (tests, bare mode)
        return None


def write_cookie(value: Optional[str]) -> None:
    """Set (or with None delete) the cookie in this browser through an empty same-origin iframe."""
    import streamlit as st

    st.iframe(cookie_script(value), height="content")
