"""The experimenter password and the app's two doors (console login, participant links).

Password: from `PECAN_STUDY_ADMIN_PASSWORD` or Streamlit secrets (`admin_password`), at least
MIN_PASSWORD_LENGTH (12) characters (a shorter one keeps the console locked and stops
`python -m study.app.auth`, which `scripts/run_app.sh` runs before starting the server); if
neither is set, generated at first start and written to a 0600 file beside the hash for the
experimenter to read (`data/admin_password.txt`; never printed: under systemd the terminal is the
journal), and only its bcrypt hash kept (default `data/admin_password.hash`, override with
`PECAN_STUDY_ADMIN_HASH_FILE`).

The client (`client_id`): the browser's address. Behind a reverse proxy Streamlit sees only the
proxy's, so a connection from a trusted proxy (`PECAN_STUDY_TRUSTED_PROXIES`: addresses or
networks, comma-separated; default `127.0.0.1,::1`, a proxy on the same host; empty: none) is
keyed on the address that proxy put in `X-Forwarded-For` (the rightmost entry that is not itself a
trusted proxy); from any other address the header is ignored, so a client cannot choose its key.

Console login (`console_login`): per client the first 3 wrong passwords are free, then each
costs a growing wait (1, 2, 4, ... s, at most 60 s) before the next try is even checked, and the
10th wrong password in a row locks the client out for 15 minutes with a `console_lockout` event.
Over all clients together at most LOGIN_GLOBAL_FAILURES (50) wrong passwords per
LOGIN_GLOBAL_WINDOW_S (15 min) are checked; beyond that every login waits for the window
(`console_global_lockout` event): many addresses cannot multiply the guesses. Participant links
(`participant_link_ok`): a token that opens no session is refused with a message; such visits
are counted, not logged one row each: one `bad_token_visits` event (visits, distinct clients,
refused) at most once a minute, and a client with more than 10 bad links in a minute is refused
before any database lookup. A study's anonymous link registers at most JOINS_PER_WINDOW (30)
participants per JOIN_WINDOW_S (10 min) from one client: an online panel's participants each
come from their own address; 30 leaves room for a lab or a household behind one NAT. See
`study.app.ratelimit`; the limits live in this process (a restart clears them).
"""

from __future__ import annotations

import hmac
import ipaddress
import math
import os
import secrets
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

import bcrypt

from study.app.ratelimit import Throttle, VisitCounter

ROOT = Path(__file__).resolve().parents[2]
MIN_PASSWORD_LENGTH = 12
ENV_PASSWORD = "PECAN_STUDY_ADMIN_PASSWORD"
LOCAL_CLIENT = "local"  # Streamlit gives no IP address for some connections (e.g. tests)

LOGIN_THROTTLE = Throttle(free=3, base_s=1.0, max_delay_s=60.0, lockout_after=10, lockout_s=900.0)
# wrong console passwords over every client together
LOGIN_GLOBAL_FAILURES, LOGIN_GLOBAL_WINDOW_S = 50, 900.0
LOGIN_GLOBAL = VisitCounter(per_window=LOGIN_GLOBAL_FAILURES, window_s=LOGIN_GLOBAL_WINDOW_S,
                            flush_s=LOGIN_GLOBAL_WINDOW_S)
ALL_CLIENTS = "*"  # LOGIN_GLOBAL's one key
ENV_TRUSTED_PROXIES = "PECAN_STUDY_TRUSTED_PROXIES"
DEFAULT_TRUSTED_PROXIES = "127.0.0.1,::1"
BAD_TOKENS = VisitCounter(per_window=10, window_s=60.0, flush_s=60.0)
INVALID_LINK = ("This participant link is not valid (unknown or expired token). "
                "Please ask the experimenter for a new link.")


def hash_path() -> Path:
    return Path(os.environ.get("PECAN_STUDY_ADMIN_HASH_FILE", ROOT / "data" / "admin_password.hash"))


def configured_password() -> Optional[str]:
    """The password set by the environment or Streamlit secrets, if any."""
    env = os.environ.get(ENV_PASSWORD)
    if env:
        return env
    try:
        import streamlit as st

        value = st.secrets.get("admin_password")  # raises when there is no secrets file
        return str(value) if value else None
    except Exception:
        return None


def password_problem() -> Optional[str]:
    """Why the configured password must not be used (too short), or None."""
    configured = configured_password()
    if configured is not None and len(configured) < MIN_PASSWORD_LENGTH:
        return (
            f"the experimenter password ({ENV_PASSWORD} or admin_password in the Streamlit "
            f"secrets) is {len(configured)} characters long; use at least {MIN_PASSWORD_LENGTH}"
        )
    return None


def password_file() -> Path:
    """Where a generated password is written for the experimenter to read: beside the hash file,
    with the suffix `.txt` (default `data/admin_password.txt`)."""
    return hash_path().with_suffix(".txt")


def _write_private(path: Path, data: bytes) -> None:
    """`data` into a new file `path` readable by its owner only (0600); an old file is replaced."""
    path.unlink(missing_ok=True)  # O_EXCL below: never through a planted symlink
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def ensure_password(echo=print) -> Optional[str]:
    """Make sure a password exists. Returns a newly generated one, else None. The new password goes
    to `password_file()` (0600), never to the terminal (which systemd keeps in the journal);
    `echo` says where it is."""
    if configured_password() or hash_path().is_file():
        return None
    password = secrets.token_urlsafe(12)
    path = hash_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    shown = password_file()
    _write_private(shown, f"{password}\n".encode())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(bcrypt.hashpw(password.encode(), bcrypt.gensalt()))
    echo(f"\n  Experimenter console password generated: it is in {shown} (readable by this user only;\n"
         f"  delete that file once you have it: the app keeps only the hash, {path}).\n")
    return password


def check_password(candidate: str) -> bool:
    """Whether `candidate` is the experimenter password (never true for a too-short configured one)."""
    if not candidate:
        return False
    configured = configured_password()
    if configured:
        if password_problem():
            return False
        return hmac.compare_digest(candidate.encode(), configured.encode())
    path = hash_path()
    if not path.is_file():
        return False
    return bcrypt.checkpw(candidate.encode(), path.read_bytes().strip())


# ------------------------------------------------------------------- the doors (Streamlit side)
Network = ipaddress.IPv4Network | ipaddress.IPv6Network


def trusted_proxies(raw: Optional[str] = None) -> list[Network]:
    """The proxies whose `X-Forwarded-For` is believed: `raw`, else `$PECAN_STUDY_TRUSTED_PROXIES`
    (default 127.0.0.1,::1). ValueError names an entry that is no address or network."""
    text = os.environ.get(ENV_TRUSTED_PROXIES, DEFAULT_TRUSTED_PROXIES) if raw is None else raw
    nets = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        try:
            nets.append(ipaddress.ip_network(part, strict=False))
        except ValueError:
            raise ValueError(f"{ENV_TRUSTED_PROXIES}: {part!r} is not an IP address or network "
                             "(e.g. 127.0.0.1 or 10.0.0.0/24)") from None
    return nets


def _address(text: str) -> Optional[ipaddress.IPv4Address | ipaddress.IPv6Address]:
    text = text.strip()
    if text.startswith("[") and "]" in text:  # [v6]:port
        text = text[1:text.index("]")]
    elif text.count(":") == 1:  # v4:port
        text = text.split(":")[0]
    try:
        addr = ipaddress.ip_address(text)
    except ValueError:
        return None
    return addr.ipv4_mapped or addr if isinstance(addr, ipaddress.IPv6Address) else addr


def real_client(peer: Optional[str], forwarded_for: list[str], trusted: list[Network]) -> str:
    """The client a connection from `peer` stands for: `peer` itself unless it is a trusted proxy;
    then the rightmost address of the `X-Forwarded-For` values that is not a trusted proxy (each
    proxy appends the address it saw; what a client wrote itself is further left and ignored).
    An unparsable entry where the client should be: `peer`."""
    if not peer:
        return LOCAL_CLIENT
    peer_addr = _address(peer)
    if peer_addr is None or not any(peer_addr in n for n in trusted):
        return peer
    hops = [h for value in forwarded_for for h in value.split(",") if h.strip()]
    for hop in reversed(hops):
        addr = _address(hop)
        if addr is None:
            return peer
        if not any(addr in n for n in trusted):
            return str(addr)
    return str(_address(hops[0])) if hops else peer


def client_id() -> str:
    """The key the rate limits count under: the browser's address (`real_client`: through a
    trusted proxy, the address it forwarded)."""
    try:
        import streamlit as st

        ctx = st.context
        ip = ctx.ip_address  # None for a loopback connection (Streamlit hides it) and for no connection
        headers = ctx.headers
        forwarded = list(headers.get_all("X-Forwarded-For")) if headers is not None else []
    except Exception:
        return LOCAL_CLIENT
    if not isinstance(ip, str) or not ip:
        if headers is None or not len(headers):
            return LOCAL_CLIENT  # no browser connection (AppTest)
        ip = "127.0.0.1"  # Streamlit reports loopback peers as None
    return real_client(ip, forwarded, trusted_proxies())


def _log(kind: str, message: Optional[str], payload: dict[str, Any]) -> None:
    """An event in the app's database (a logging failure never opens or closes a door)."""
    try:
        from db import event_log
        from study.app import context

        event_log.log_event(context.db_engine(), kind, message, payload=payload, now=context.now())
    except Exception as exc:  # noqa: BLE001
        print(f"could not log {kind}: {exc}", file=sys.stderr)


def login_attempt(candidate: str, client: str, log: Callable[[str, Optional[str], dict], None] = _log
                  ) -> tuple[bool, Optional[str]]:
    """(logged in, message to show instead of checking) for one console login try by `client`.

    The password is not even checked while the client has to wait or is locked out.
    """
    problem = password_problem()
    if problem:
        return False, f"The console is locked: {problem}. Set a longer one and restart the app."
    if not LOGIN_GLOBAL.allowed(ALL_CLIENTS):
        return False, ("Too many wrong passwords from many computers: the console is locked for "
                       f"everyone for up to {math.ceil(LOGIN_GLOBAL_WINDOW_S / 60)} minutes. "
                       "Restarting the app server clears it.")
    wait = LOGIN_THROTTLE.wait_s(client)
    if wait > 0:
        if LOGIN_THROTTLE.locked(client):
            return False, (f"Too many wrong passwords from this computer: the console is locked "
                           f"for {math.ceil(wait / 60)} more minute(s).")
        return False, f"Too many wrong passwords: wait {math.ceil(wait)} s before trying again."
    if check_password(candidate):
        LOGIN_THROTTLE.success(client)
        return True, None
    LOGIN_GLOBAL.visit(ALL_CLIENTS)
    if not LOGIN_GLOBAL.allowed(ALL_CLIENTS):
        log("console_global_lockout", "console login locked for every client after many wrong passwords",
            {"failures": LOGIN_GLOBAL_FAILURES, "seconds": LOGIN_GLOBAL_WINDOW_S})
    if LOGIN_THROTTLE.failure(client):
        log("console_lockout", "console login locked out after repeated wrong passwords",
            {"client": client, "failures": LOGIN_THROTTLE.failures(client),
             "seconds": LOGIN_THROTTLE.lockout_s})
    return False, None


def console_login(candidate: str) -> bool:
    """The console's login check (`study.app.console.login`): True if `candidate` is right.

    While the client must wait or is locked out, shows why and stops the page run without
    checking the password.
    """
    import streamlit as st

    ok, message = login_attempt(candidate, client_id())
    if message:
        st.error(message)
        st.stop()
    return ok


def token_check(token: Any, client: str, exists: Callable[[str], bool],
                log: Callable[[str, Optional[str], dict], None] = _log) -> Optional[str]:
    """None if `token` may be opened; else the message for the visitor.

    A visit with a token that opens no session is counted (not logged on its own); the counts go
    to one `bad_token_visits` event per BAD_TOKENS.flush_s. A client over its limit is refused
    without a database lookup.
    """
    refused = not BAD_TOKENS.allowed(client)
    if not refused and isinstance(token, str) and token.strip() and exists(token):
        return None
    BAD_TOKENS.visit(client, refused=refused)
    summary = BAD_TOKENS.take_summary()
    if summary is not None:
        log("bad_token_visits", f"{summary.visits} visit(s) with an invalid participant link",
            {"visits": summary.visits, "clients": summary.clients, "refused": summary.refused,
             "seconds": round(summary.seconds, 1)})
    if refused:
        return "Too many invalid participant links from this computer. Please wait a minute and ask the experimenter."
    return INVALID_LINK


BAD_STUDY_LINKS = VisitCounter(per_window=10, window_s=60.0, flush_s=60.0)
# registrations through a study link per client: at most JOINS_PER_WINDOW per JOIN_WINDOW_S
JOINS_PER_WINDOW, JOIN_WINDOW_S = 30, 600.0
JOINS = VisitCounter(per_window=JOINS_PER_WINDOW, window_s=JOIN_WINDOW_S, flush_s=JOIN_WINDOW_S)
INVALID_STUDY_LINK = "This study link is not valid. Please check the address you were given."
CLOSED_STUDY = ("This study is closed: it is not taking new participants at the moment. "
                "Thank you for your interest.")


@dataclass(frozen=True)
class JoinOutcome:
    """What a visit of a study link gave: a new participant's token, or the page to show instead
    (`closed`: the study is closed; otherwise `message` says why the link was refused)."""

    token: Optional[str] = None
    message: Optional[str] = None
    closed: bool = False


def study_link_visit(study_id: Any, join_key: Any, client: str, join: Callable[[], str],
                     check: Callable[[], None], log: Callable[[str, Optional[str], dict], None] = _log) -> JoinOutcome:
    """A visit of `?study=<id>&join=<key>` (`study.app.participant.join`): `check()` raises
    `db.errors.BadStudyLink`/`StudyClosed`, `join()` registers and returns the token.

    Bad links are rate limited and logged in aggregate like bad tokens (`bad_study_link_visits`
    events; more than 10 a minute from one client are refused before any database lookup); one
    client may register at most JOINS_PER_WINDOW participants per JOIN_WINDOW_S (a reload keeps
    the participant: the page moves to `?token=`).
    """
    from db.errors import BadStudyLink, StudyClosed

    refused = not BAD_STUDY_LINKS.allowed(client)
    if not refused:
        try:
            check()
        except StudyClosed:
            return JoinOutcome(closed=True, message=CLOSED_STUDY)
        except BadStudyLink:
            pass
        else:
            if not JOINS.allowed(client):
                log("join_refused", "too many registrations through a study link from one client",
                    {"client": client, "limit": JOINS_PER_WINDOW, "seconds": JOIN_WINDOW_S})
                return JoinOutcome(message="Too many new sessions were started from this computer. "
                                           "Please wait a few minutes or ask the experimenter.")
            JOINS.visit(client)
            return JoinOutcome(token=join())
    BAD_STUDY_LINKS.visit(client, refused=refused)
    summary = BAD_STUDY_LINKS.take_summary()
    if summary is not None:
        log("bad_study_link_visits", f"{summary.visits} visit(s) with an invalid study link",
            {"visits": summary.visits, "clients": summary.clients, "refused": summary.refused,
             "seconds": round(summary.seconds, 1)})
    if refused:
        return JoinOutcome(message="Too many invalid study links from this computer. Please wait a minute.")
    return JoinOutcome(message=INVALID_STUDY_LINK)


def participant_link_ok(token: Any) -> bool:
    """The participant page's door (`study.app.participant.get_engine`): True if `token` opens
    a session; otherwise shows the message and returns False."""
    import streamlit as st

    from db import study_sessions
    from study.app import context

    message = token_check(token, client_id(),
                          lambda t: study_sessions.get_session_by_token(context.db_engine(), t) is not None)
    if message:
        st.error(message)
        return False
    return True


def token_key_problem() -> Optional[str]:
    """Why this process must not serve the configured database's links (`db.tokens`): no key
    configured for a PostgreSQL database, or a key other than the one its links were issued
    under (the message names the variable to set); None when the key is right or nothing can
    be checked yet (a SQLite file not created, an unreachable database: the pages report that)."""
    from db import tokens
    from db.errors import DatabaseError
    from db.session import default_url, make_engine, sqlite_path

    url = default_url()
    try:
        path = sqlite_path(url)
    except ValueError as exc:
        return str(exc)
    if path is not None and not path.is_file():
        return None  # `make app` on a fresh checkout: the key is made beside the new database
    engine = make_engine(url)
    try:
        tokens.token_key(engine)
    except tokens.TokenKeyError as exc:
        return str(exc)
    except DatabaseError:
        return None
    finally:
        engine.dispose()
    return None


def _proxies_problem() -> Optional[str]:
    try:
        trusted_proxies()
    except ValueError as exc:
        return str(exc)
    return None


def startup_problems() -> list[str]:
    """What must be fixed before the app may start: a too-short password, a bad protocol file,
    a link-token key that is missing or not the database's, a malformed trusted-proxy list."""
    from study.protocols import check_all_protocols

    problems = [p for p in [password_problem(), token_key_problem(), _proxies_problem()] if p]
    return problems + check_all_protocols()


def main() -> int:
    """`python -m study.app.auth` (scripts/run_app.sh): check the set-up, create a password."""
    problems = startup_problems()
    for p in problems:
        print(f"error: {p}", file=sys.stderr)
    if problems:
        return 1
    ensure_password()
    return 0


if __name__ == "__main__":
    sys.exit(main())
