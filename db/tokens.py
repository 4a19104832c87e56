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
3. A SQLite file database: `<database file>.token-key` beside it, created 0600 on first use (the
   key follows the database, whatever the working directory).
4. An in-memory SQLite database: a random key for this process (the database dies with it).

A PostgreSQL database without 1 or 2 is refused (`TokenKeyError`, naming both variables): a
key made in each working directory (the old `data/token.key`) silently broke links between
hosts or between a server and a `participants add` run elsewhere.

The database remembers which key its links were issued under: the `settings` row
`token_key_fingerprint` holds HMAC-SHA256(key, FINGERPRINT_LABEL), written by the first process
that uses a key on it. Every later process compares its key's fingerprint before hashing any
token and refuses (`TokenKeyMismatch`) with another key, saying which variable to set; so a
second host with a forgotten or different key fails at start (`python -m study.app.auth`, run by
`scripts/run_app.sh`) instead of turning every link into "not valid". A key deliberately
replaced (every link then has to be re-issued): `pecan-study db forget-token-key`.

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

from db.errors import TokenKeyError, TokenKeyMismatch  # noqa: F401 (raised here; their home is db.errors)

ENV_KEY = "PECAN_STUDY_TOKEN_KEY"
ENV_KEY_FILE = "PECAN_STUDY_TOKEN_KEY_FILE"
KEY_SUFFIX = ".token-key"
MIN_KEY_CHARS = 32
TOKEN_BYTES = 24  # 192 bits of randomness per link
HASH_CHARS = 64  # hex digest length: what `sessions.token` holds
FINGERPRINT_SETTING = "token_key_fingerprint"  # `settings.name` of the key's fingerprint
FINGERPRINT_LABEL = b"pecan-study token key fingerprint v1"

_LOCK = threading.Lock()
_FILE_KEYS: dict[str, bytes] = {}
_VERIFIED: set[tuple[str, str]] = set()  # (database URL, fingerprint) checked in this process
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
    `PECAN_STUDY_TOKEN_KEY` or the database is in memory (a per-process key). TokenKeyError for
    PostgreSQL without either variable."""
    if os.environ.get(ENV_KEY):
        return None
    if os.environ.get(ENV_KEY_FILE):
        return Path(os.environ[ENV_KEY_FILE]).expanduser().absolute()
    if url.get_backend_name() == "sqlite":
        db_file = _database_file(url)
        return None if db_file is None else Path(f"{db_file}{KEY_SUFFIX}").absolute()
    raise TokenKeyError(
        f"a PostgreSQL study database needs its link-token key configured: set {ENV_KEY} (the same "
        f"secret on every server and for every pecan-study command; e.g. "
        f"`python -c \"import secrets; print(secrets.token_hex(32))\"`) or {ENV_KEY_FILE} (a file "
        "every process reads; created 0600 if missing). See docs/deploy.md."
    )


def key_source(url: Any) -> str:
    """Where this process takes the key of `url` from, for messages."""
    if os.environ.get(ENV_KEY):
        return f"${ENV_KEY}"
    path = key_path(url)
    return "a per-process key (in-memory database)" if path is None else f"the key file {path}"


def _read_or_create(path: Path) -> bytes:
    """The key in `path`, created (random, 0600, atomically: two processes agree) if missing."""
    try:
        text = path.read_text(encoding="ascii").strip()
    except FileNotFoundError:
        text = ""
    except (OSError, UnicodeDecodeError) as exc:
        raise TokenKeyError(f"cannot read the token key file {path}: {exc}") from None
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
        raise TokenKeyError(f"the token key in {path} is shorter than {MIN_KEY_CHARS} characters")
    return text.encode()


def resolve_key(url: Any) -> bytes:
    """The key for the database at `url` (see the module doc), without checking it against the
    database (`token_key` does; the migration that first hashed tokens uses this)."""
    env = os.environ.get(ENV_KEY)
    if env:
        if len(env.strip()) < MIN_KEY_CHARS:
            raise TokenKeyError(f"{ENV_KEY} must be at least {MIN_KEY_CHARS} characters long")
        return env.strip().encode()
    path = key_path(url)
    if path is None:
        return _MEMORY_KEY
    cache = str(path.resolve())
    with _LOCK:
        if cache not in _FILE_KEYS:
            _FILE_KEYS[cache] = _read_or_create(path)
        return _FILE_KEYS[cache]


def fingerprint(key: bytes) -> str:
    """What the database stores about `key`: HMAC-SHA256(key, FINGERPRINT_LABEL), hex (reveals
    nothing of the key, and differs for every other key)."""
    return hmac.new(key, FINGERPRINT_LABEL, hashlib.sha256).hexdigest()


def _stored_fingerprint(engine: Any, mine: str) -> Optional[str]:
    """The database's fingerprint, recording `mine` if it has none; None when the database has
    no `settings` table yet (not migrated: nothing to compare with)."""
    from sqlalchemy import inspect, text

    from db.session import run_write

    if "settings" not in inspect(engine).get_table_names():
        return None

    def record(s: Any) -> str:
        row = s.execute(text("SELECT value FROM settings WHERE name = :n"), {"n": FINGERPRINT_SETTING}).first()
        if row is not None:
            return str(row[0])
        s.execute(text("INSERT INTO settings (name, value) VALUES (:n, :v)"), {"n": FINGERPRINT_SETTING, "v": mine})
        return mine

    return run_write(engine, record)  # a unique race between two first processes: re-read


def verify_key(engine: Any, key: bytes) -> None:
    """Refuse (`TokenKeyMismatch`, naming the variable to set) when the database's links were
    issued under another key; the first use records this key's fingerprint. Checked once per
    process, database and key."""
    mine = fingerprint(key)
    done = (engine.url.render_as_string(hide_password=False), mine)
    if done in _VERIFIED:
        return
    stored = _stored_fingerprint(engine, mine)
    if stored is not None and not hmac.compare_digest(stored, mine):
        raise TokenKeyMismatch(
            f"this process's link-token key ({key_source(engine.url)}) is not the key this database's "
            f"participant links were issued under: with it every link would be refused. Set {ENV_KEY} "
            f"(or {ENV_KEY_FILE}) to the key the other servers and commands use. To replace the key on "
            "purpose (every link must then be re-issued): `pecan-study db forget-token-key`."
        )
    with _LOCK:
        _VERIFIED.add(done)


def token_key(engine: Any) -> bytes:
    """The secret key link tokens of `engine`'s database are hashed with (see the module doc),
    checked against the fingerprint the database holds (TokenKeyMismatch for another key)."""
    key = resolve_key(engine.url)
    verify_key(engine, key)
    return key


def forget_fingerprint(engine: Any) -> bool:
    """Delete the database's key fingerprint (the key was replaced on purpose); True if one was
    there. The next process to use a key records that one."""
    from sqlalchemy import text

    from db.session import run_write

    def drop(s: Any) -> bool:
        return s.execute(text("DELETE FROM settings WHERE name = :n"), {"n": FINGERPRINT_SETTING}).rowcount > 0

    gone = run_write(engine, drop)
    with _LOCK:
        _VERIFIED.clear()
    return gone


def forget_cached_keys() -> None:
    """Drop the keys read from files (tests that delete or replace a key file)."""
    with _LOCK:
        _FILE_KEYS.clear()
        _VERIFIED.clear()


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
