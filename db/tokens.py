"""Participant-link tokens, stored as keyed hashes (HMAC-SHA256).

A participant link carries a random 192-bit token (`secrets.token_urlsafe(24)`). The database
never holds it: `sessions.token` holds `hash_token(engine, token)`, the hex HMAC-SHA256 of the
token under a secret key, and every lookup hashes the presented token first. Someone who copies
the database file (or a backup, or its WAL) therefore cannot open anyone's session, and the clear
link exists only where it was shown: once at registration, or when the experimenter re-issues it
(`pecan-study participants reissue CODE`, the console's "Issue a new link"), which replaces the
hash and so invalidates the old link.

The key (`token_key(engine)`), first match wins:

1. `PECAN_STUDY_TOKEN_KEY`: the secret itself (at least 32 characters; e.g.
   `python -c "import secrets; print(secrets.token_hex(32))"`). Every server of one database
   must share it (PostgreSQL with several app servers: set it on all of them).
2. `PECAN_STUDY_TOKEN_KEY_FILE`: a file holding the key (created 0600 if missing).
3. A SQLite file database: `<database file>.token-key` beside it, created 0600 on first use.
4. PostgreSQL without 1 or 2: `data/token.key` (relative to the working directory), created
   0600 on first use.
5. An in-memory SQLite database: a random key for this process (the database dies with it).

Losing the key invalidates every link (re-issue them); a database copied without its key file
opens no session.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

ENV_KEY = "PECAN_STUDY_TOKEN_KEY"
ENV_KEY_FILE = "PECAN_STUDY_TOKEN_KEY_FILE"
KEY_SUFFIX = ".token-key"
SERVER_KEY_FILE = Path("data") / "token.key"
MIN_KEY_CHARS = 32
TOKEN_BYTES = 24  # 192 bits of randomness per link
HASH_CHARS = 64  # hex digest length: what `sessions.token` holds

_LOCK = threading.Lock()
_FILE_KEYS: dict[str, bytes] = {}
_MEMORY_KEY = secrets.token_bytes(32)


@dataclass(frozen=True)
class IssuedToken:
    """A new link token: `clear` goes into the link (shown once), `digest` into `sessions.token`."""

    clear: str
    digest: str


def _database_file(url: Any) -> Optional[Path]:
    """The SQLite file of a SQLAlchemy URL (None: PostgreSQL, or an in-memory SQLite database)."""
    if url.get_backend_name() != "sqlite" or url.database in (None, "", ":memory:"):
        return None
    return Path(url.database)


def key_path(url: Any) -> Optional[Path]:
    """Where the key of the database at `url` (a SQLAlchemy URL) is kept: None when it comes from
    `PECAN_STUDY_TOKEN_KEY` or the database is in memory (a per-process key)."""
    if os.environ.get(ENV_KEY):
        return None
    if os.environ.get(ENV_KEY_FILE):
        return Path(os.environ[ENV_KEY_FILE])
    if url.get_backend_name() == "sqlite":
        db_file = _database_file(url)
        return None if db_file is None else Path(f"{db_file}{KEY_SUFFIX}")
    return SERVER_KEY_FILE


def _read_or_create(path: Path) -> bytes:
    """The key in `path`, created (random, 0600, atomically: two processes agree) if missing."""
    try:
        text = path.read_text(encoding="ascii").strip()
    except FileNotFoundError:
        text = ""
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read the token key file {path}: {exc}") from None
    if not text:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            with os.fdopen(fd, "w", encoding="ascii") as f:
                f.write(secrets.token_hex(32) + "\n")
                f.flush()
                os.fsync(f.fileno())
            try:
                os.link(tmp, path)  # fails if another process created it first: then use theirs
            except FileExistsError:
                pass
        finally:
            tmp.unlink(missing_ok=True)
        text = path.read_text(encoding="ascii").strip()
    if len(text) < MIN_KEY_CHARS:
        raise ValueError(f"the token key in {path} is shorter than {MIN_KEY_CHARS} characters")
    return text.encode()


def token_key(engine: Any) -> bytes:
    """The secret key link tokens of `engine`'s database are hashed with (see the module doc)."""
    env = os.environ.get(ENV_KEY)
    if env:
        if len(env.strip()) < MIN_KEY_CHARS:
            raise ValueError(f"{ENV_KEY} must be at least {MIN_KEY_CHARS} characters long")
        return env.strip().encode()
    path = key_path(engine.url)
    if path is None:
        return _MEMORY_KEY
    cache = str(path.resolve())
    with _LOCK:
        if cache not in _FILE_KEYS:
            _FILE_KEYS[cache] = _read_or_create(path)
        return _FILE_KEYS[cache]


def forget_cached_keys() -> None:
    """Drop the keys read from files (tests that delete or replace a key file)."""
    with _LOCK:
        _FILE_KEYS.clear()


def hash_with(key: bytes, token: str) -> str:
    """The hex HMAC-SHA256 of `token` under `key` (what `sessions.token` stores)."""
    return hmac.new(key, token.encode("utf-8"), hashlib.sha256).hexdigest()


def hash_token(engine: Any, token: str) -> str:
    """The stored form of the link token `token` for `engine`'s database: look a session up by
    `Session.token == hash_token(engine, token)`, never by the clear token."""
    return hash_with(token_key(engine), token)


def issue_token(engine: Any) -> IssuedToken:
    """A new random link token and its stored hash: write `digest` to `sessions.token`, show
    `clear` once (in the link) and keep it nowhere. The one function that makes link tokens
    (registration, re-issue, anonymous study links)."""
    clear = secrets.token_urlsafe(TOKEN_BYTES)
    return IssuedToken(clear=clear, digest=hash_token(engine, clear))
