"""The app's doors (issue 19 D11): console login rate-limited with a growing delay and a lockout
event, the environment password checked for length, bad-token visits rate-limited and logged in
aggregate. Times come from a fake clock: no test sleeps."""

from __future__ import annotations

from pathlib import Path

import pytest
from sqlalchemy import func, select
from streamlit.testing.v1 import AppTest

from db import models as m
from db import enrollment
from db.models import utcnow
from db.session import init_db, session_scope
from study.app import auth, dev
from study.app.ratelimit import Throttle, VisitCounter
from study.protocols import load_protocol

FAKES = Path(__file__).resolve().parents[1] / "study" / "fakes.py"
MAIN = str(Path(__file__).resolve().parents[2] / "study" / "app" / "main.py")
GOOD = "correct-horse-battery"


class Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture()
def clock(monkeypatch) -> Clock:
    """Fresh limiters of the same settings as the app's, on a fake clock."""
    c = Clock()
    t = auth.LOGIN_THROTTLE
    monkeypatch.setattr(auth, "LOGIN_THROTTLE", Throttle(
        free=t.free, base_s=t.base_s, max_delay_s=t.max_delay_s, lockout_after=t.lockout_after,
        lockout_s=t.lockout_s, clock=c))
    b = auth.BAD_TOKENS
    monkeypatch.setattr(auth, "BAD_TOKENS", VisitCounter(
        per_window=b.per_window, window_s=b.window_s, flush_s=b.flush_s, clock=c))
    monkeypatch.setenv("PECAN_STUDY_ADMIN_PASSWORD", GOOD)
    return c


class Log:
    def __init__(self) -> None:
        self.rows: list[tuple[str, str | None, dict]] = []

    def __call__(self, kind: str, message: str | None, payload: dict) -> None:
        self.rows.append((kind, message, payload))

    def kinds(self) -> list[str]:
        return [k for k, _, _ in self.rows]


# ------------------------------------------------------------------------------- the throttle
def test_delay_grows_after_the_free_failures_then_locks_out() -> None:
    c = Clock()
    t = Throttle(free=3, base_s=1.0, max_delay_s=60.0, lockout_after=10, lockout_s=900.0, clock=c)
    waits, locks = [], []
    for _ in range(10):
        locks.append(t.failure("a"))
        waits.append(t.wait_s("a"))
    assert waits == [0, 0, 0, 1, 2, 4, 8, 16, 32, 900]
    assert locks == [False] * 9 + [True] and t.locked("a")
    assert t.wait_s("b") == 0 and not t.locked("b")  # per client
    c.now += 900
    assert t.wait_s("a") == 0 and not t.locked("a")
    assert t.failure("a") is False and t.failures("a") == 1  # a served lockout starts again
    t.success("a")
    assert t.failures("a") == 0


def test_throttle_memory_is_bounded() -> None:
    t = Throttle(max_clients=100, clock=Clock())
    for i in range(1000):
        t.failure(f"10.0.{i // 256}.{i % 256}")
    assert len(t._records) == 100


# ------------------------------------------------------------------------------ console login
def _guess_for(clock: Clock, seconds: int, client: str = "10.0.0.9") -> tuple[int, Log]:
    """The audit's attacker: one wrong password a second for `seconds`; how many were checked."""
    log, checked = Log(), 0
    real = auth.check_password

    def counting(candidate: str) -> bool:
        nonlocal checked
        checked += 1
        return real(candidate)

    auth.check_password = counting
    try:
        for i in range(seconds):
            auth.login_attempt(f"guess-{i}", client, log=log)
            clock.now += 1.0
    finally:
        auth.check_password = real
    return checked, log


def test_78_guesses_a_second_are_mostly_refused_unchecked_and_lock_out(clock: Clock) -> None:
    checked, log = _guess_for(clock, 78)
    assert checked == 10  # was 78: every guess cost a bcrypt check and nothing stopped it
    assert log.kinds() == ["console_lockout"]
    assert log.rows[0][2]["client"] == "10.0.0.9" and log.rows[0][2]["failures"] == 10
    ok, message = auth.login_attempt(GOOD, "10.0.0.9", log=log)
    assert not ok and "locked" in message  # even the right password, while locked out
    assert auth.login_attempt(GOOD, "10.0.0.10", log=log) == (True, None)  # another client


def test_a_typo_costs_nothing_and_success_clears_the_count(clock: Clock) -> None:
    log = Log()
    for _ in range(2):
        assert auth.login_attempt("typo", "c", log=log) == (False, None)
    assert auth.login_attempt(GOOD, "c", log=log) == (True, None)
    assert auth.LOGIN_THROTTLE.failures("c") == 0 and log.rows == []


def test_waiting_message_names_the_seconds(clock: Clock) -> None:
    for _ in range(5):  # five wrong passwords, each after the wait the previous one imposed
        clock.now += auth.LOGIN_THROTTLE.wait_s("c")
        assert auth.login_attempt("wrong", "c", log=Log()) == (False, None)
    ok, message = auth.login_attempt(GOOD, "c", log=Log())
    assert not ok and message == "Too many wrong passwords: wait 2 s before trying again."
    clock.now += 2
    assert auth.login_attempt(GOOD, "c", log=Log()) == (True, None)


@pytest.mark.parametrize("password", ["pw", "secret-pw", "x" * 11])
def test_short_environment_password_is_refused(monkeypatch, capsys, password: str) -> None:
    monkeypatch.setenv("PECAN_STUDY_ADMIN_PASSWORD", password)
    assert f"is {len(password)} characters long; use at least 12" in auth.password_problem()
    assert auth.check_password(password) is False
    ok, message = auth.login_attempt(password, "c", log=Log())
    assert not ok and "The console is locked" in message
    assert auth.main() == 1  # scripts/run_app.sh stops before starting the server
    assert "use at least 12" in capsys.readouterr().err


def test_long_enough_environment_password_is_accepted(monkeypatch) -> None:
    monkeypatch.setenv("PECAN_STUDY_ADMIN_PASSWORD", "x" * 12)
    assert auth.password_problem() is None and auth.check_password("x" * 12)


# -------------------------------------------------------------------------------- bad tokens
def test_bad_token_visits_are_limited_and_logged_in_aggregate(clock: Clock) -> None:
    """The audit: 200 reruns with bad tokens in 99 s wrote 200 event rows."""
    log, lookups = Log(), []

    def exists(token: str) -> bool:
        lookups.append(token)
        return token == "good-token"

    messages = []
    for i in range(200):
        messages.append(auth.token_check(f"bad-{i}", "10.0.0.7", exists, log=log))
        clock.now += 99 / 200
    assert all(messages)
    assert len(log.rows) == 1  # one aggregate row per minute (the second minute is still open)
    kind, _, payload = log.rows[0]
    assert kind == "bad_token_visits" and payload["clients"] == 1
    assert len(lookups) <= 2 * auth.BAD_TOKENS.per_window  # over the limit: no database lookup
    assert "Too many invalid participant links" in messages[-1]
    assert auth.token_check("good-token", "10.0.0.8", exists, log=log) is None  # others unaffected
    clock.now += 60
    auth.token_check("bad-last", "10.0.0.7", exists, log=log)
    assert len(log.rows) == 2
    assert sum(r[2]["visits"] for r in log.rows) == 201


def test_empty_or_odd_tokens_never_reach_the_database(clock: Clock) -> None:
    def exists(token: str) -> bool:
        raise AssertionError("looked up")

    for token in ("", "   ", None, 12):
        assert auth.token_check(token, "c", exists, log=Log())


# ------------------------------------------------------------------------ in the running app
@pytest.fixture()
def app_db(tmp_path: Path, monkeypatch, clock):
    url = f"sqlite:///{tmp_path / 'app.sqlite'}"
    monkeypatch.setenv("PECAN_STUDY_DB_URL", url)
    monkeypatch.setenv(dev.ENV, f"{FAKES}:app_resources")  # the tests' tiny models (tests/study/fakes.py)
    monkeypatch.setenv("PECAN_STUDY_ADMIN_HASH_FILE", str(tmp_path / "admin.hash"))
    dev.clear_cache()
    engine = init_db(url)
    p = load_protocol("driving")
    enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    yield engine
    dev.clear_cache()
    engine.dispose()


def _events(engine, kind: str) -> int:
    with session_scope(engine, read_only=True) as s:
        return s.scalar(select(func.count()).select_from(m.Event).where(m.Event.kind == kind))


def _login(at: AppTest, password: str) -> AppTest:
    at.text_input(key="admin_pw").input(password)
    next(b for b in at.button if b.label == "Log in").click().run()
    return at


def test_console_locks_out_in_the_app(app_db, clock: Clock) -> None:
    at = AppTest.from_file(MAIN, default_timeout=60).run()
    for _ in range(10):
        _login(at, "wrong-password")
        clock.now += 61  # past every delay before the lockout
    assert _events(app_db, "console_lockout") == 1
    _login(at, GOOD)
    assert not at.tabs and any("locked" in e.value for e in at.error)
    clock.now += 900
    _login(at, GOOD)
    assert len(at.tabs) == 3


def test_bad_token_pages_write_no_row_each(app_db, clock: Clock) -> None:
    for i in range(5):
        at = AppTest.from_file(MAIN, default_timeout=60)
        at.query_params["token"] = f"nonsense-{i}"
        at.run()
        assert not at.exception and any("not valid" in e.value for e in at.error)
    with session_scope(app_db, read_only=True) as s:
        assert s.scalar(select(func.count()).select_from(m.Event)) <= 1


# ------------------------------------------------ the real client behind a proxy (issue 33, item 2)
TRUSTED = auth.trusted_proxies("127.0.0.1,::1,10.0.0.0/24")


@pytest.mark.parametrize("peer, forwarded, client", [
    ("127.0.0.1", ["198.51.100.7"], "198.51.100.7"),  # nginx on the host appended the client
    ("127.0.0.1", ["6.6.6.6, 198.51.100.7"], "198.51.100.7"),  # what the client wrote itself is ignored
    ("127.0.0.1", ["198.51.100.7, 10.0.0.3"], "198.51.100.7"),  # two proxies: the rightmost untrusted
    ("127.0.0.1", ["6.6.6.6", "198.51.100.7"], "198.51.100.7"),  # the header repeated
    ("127.0.0.1", [], "127.0.0.1"),  # a local browser, no proxy
    ("127.0.0.1", ["not-an-address"], "127.0.0.1"),
    ("::ffff:127.0.0.1", ["2001:db8::5"], "2001:db8::5"),
    ("203.0.113.9", ["198.51.100.7"], "203.0.113.9"),  # not a trusted proxy: its header counts for nothing
    (None, ["198.51.100.7"], auth.LOCAL_CLIENT),
])
def test_real_client_believes_forwarded_for_only_from_a_trusted_proxy(peer, forwarded, client) -> None:
    assert auth.real_client(peer, forwarded, TRUSTED) == client


def test_trusted_proxies_from_the_environment(monkeypatch) -> None:
    monkeypatch.delenv(auth.ENV_TRUSTED_PROXIES, raising=False)
    assert [str(n) for n in auth.trusted_proxies()] == ["127.0.0.1/32", "::1/128"]
    monkeypatch.setenv(auth.ENV_TRUSTED_PROXIES, "")
    assert auth.trusted_proxies() == [] and auth.real_client("127.0.0.1", ["1.2.3.4"], []) == "127.0.0.1"
    monkeypatch.setenv(auth.ENV_TRUSTED_PROXIES, "10.0.0.0/8, nginx.lab")
    with pytest.raises(ValueError, match="PECAN_STUDY_TRUSTED_PROXIES: 'nginx.lab' is not an IP address"):
        auth.trusted_proxies()
    assert any("nginx.lab" in p for p in auth.startup_problems())


def test_many_clients_cannot_multiply_the_console_guesses(clock: Clock, monkeypatch) -> None:
    g = auth.LOGIN_GLOBAL
    monkeypatch.setattr(auth, "LOGIN_GLOBAL", VisitCounter(per_window=g.per_window, window_s=g.window_s,
                                                           flush_s=g.flush_s, clock=clock))
    log, checked = Log(), 0
    real = auth.check_password

    def counting(candidate: str) -> bool:
        nonlocal checked
        checked += 1
        return real(candidate)

    monkeypatch.setattr(auth, "check_password", counting)
    for i in range(200):  # 200 addresses, 2 guesses each (free: under every per-client limit)
        for _ in range(2):
            auth.login_attempt(f"guess-{i}", f"198.51.100.{i % 250}.{i}", log=log)
    assert checked == auth.LOGIN_GLOBAL_FAILURES  # was 400: the per-client limits never bit
    assert log.kinds() == ["console_global_lockout"]
    ok, message = auth.login_attempt(GOOD, "10.1.1.1", log=log)
    assert not ok and "locked for everyone" in message
    clock.now += auth.LOGIN_GLOBAL_WINDOW_S
    assert auth.login_attempt(GOOD, "10.1.1.1", log=log) == (True, None)
