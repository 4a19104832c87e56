"""Issue 19 D5 (tokens): participant-link tokens are stored as keyed hashes (HMAC-SHA256).

No clear token anywhere in the database file or its WAL; lookups hash the presented token; a
re-issued link invalidates the old one (also in a tab already open); the Alembic migration hashes
the clear tokens of an older database, whose links keep working; the key file is 0600 beside the
database, or the key comes from PECAN_STUDY_TOKEN_KEY.
"""

from __future__ import annotations

import hashlib
import hmac
import stat
from pathlib import Path

import pytest
from sqlalchemy import select, text
from streamlit.testing.v1 import AppTest

from db import enrollment, study_sessions
from db import tokens
from db.models import Event, Session, utcnow
from db.session import alembic_config, init_db, make_engine, session_scope
from study.app import auth, dev
from study.engine import EngineError, SessionEngine
from study.protocols import load_protocol
from study_fakes import FAKES_APP, fake_driving_resources

MAIN = str(Path(__file__).resolve().parents[2] / "study" / "app" / "main.py")


@pytest.fixture(autouse=True)
def _no_key_env(monkeypatch):
    monkeypatch.delenv(tokens.ENV_KEY, raising=False)
    monkeypatch.delenv(tokens.ENV_KEY_FILE, raising=False)
    tokens.forget_cached_keys()
    yield
    tokens.forget_cached_keys()


@pytest.fixture()
def db(tmp_path: Path):
    url = f"sqlite:///{tmp_path / 'study.sqlite'}"
    engine = init_db(url)
    p = load_protocol("driving")
    enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    yield engine
    engine.dispose()


def _file_bytes(db_path: Path) -> bytes:
    return b"".join(p.read_bytes() for p in (db_path, Path(f"{db_path}-wal")) if p.exists())


def test_the_database_file_holds_no_clear_token(db, tmp_path: Path) -> None:
    regs = [enrollment.register_participant(db, f"T{i:02d}", "driving", now=utcnow()) for i in range(5)]
    reissued = enrollment.reissue_token(db, "T03", now=utcnow())
    with session_scope(db, read_only=True) as s:
        stored = dict(s.execute(select(Session.id, Session.token)).all())
    key = (tmp_path / "study.sqlite.token-key").read_text().strip().encode()
    for reg in regs:
        clear = reissued if reg.code == "T03" else reg.token
        assert stored[reg.session_id] == hmac.new(key, clear.encode(), hashlib.sha256).hexdigest()
    raw = _file_bytes(tmp_path / "study.sqlite")
    db.dispose()  # checkpoint the WAL into the file too
    raw += _file_bytes(tmp_path / "study.sqlite")
    for clear in [r.token for r in regs] + [reissued]:
        assert clear.encode() not in raw
    assert stored[regs[0].session_id].encode() in raw  # the test reads the right bytes


def test_lookups_hash_the_presented_token(db) -> None:
    reg = enrollment.register_participant(db, "T01", "driving", now=utcnow())
    assert study_sessions.session_id_for_token(db, reg.token) == reg.session_id
    assert study_sessions.get_session_by_token(db, reg.token).id == reg.session_id
    digest = tokens.hash_token(db, reg.token)
    assert study_sessions.session_id_for_token(db, digest) is None  # the stored hash is not a link
    for bad in ("", " ", None, 42, "x" * 10_000, reg.token + "\x00"):
        assert study_sessions.session_id_for_token(db, bad) is None


def test_reissue_invalidates_the_old_link(db) -> None:
    reg = enrollment.register_participant(db, "T01", "driving", now=utcnow())
    new = enrollment.reissue_token(db, "T01", "driving", now=utcnow())
    assert new != reg.token and len(new) == 32
    assert study_sessions.session_id_for_token(db, reg.token) is None
    assert study_sessions.session_id_for_token(db, new) == reg.session_id
    with pytest.raises(EngineError) as err:
        SessionEngine.open(db, reg.token, resources=fake_driving_resources())
    assert err.value.kind == "bad_token"
    assert SessionEngine.open(db, new, resources=fake_driving_resources()).session_id == reg.session_id
    with session_scope(db, read_only=True) as s:
        events = s.execute(select(Event.kind, Event.message, Event.payload).where(Event.kind == "link_reissued")).all()
    assert len(events) == 1 and new not in str(events) and reg.token not in str(events)


def test_reissue_refuses_unknown_and_withdrawn_codes(db) -> None:
    enrollment.register_participant(db, "T01", "driving", now=utcnow())
    with pytest.raises(ValueError, match="unknown participant code 'T09'"):
        enrollment.reissue_token(db, "T09", now=utcnow())
    with pytest.raises(ValueError, match="not enrolled in study 'robot'"):
        enrollment.reissue_token(db, "T01", "robot", now=utcnow())
    enrollment.withdraw_participant(db, "T01", now=utcnow())
    with pytest.raises(ValueError, match="withdrawn"):
        enrollment.reissue_token(db, "T01", now=utcnow())


def test_cli_reissue_prints_a_new_link_and_list_shows_none(db, tmp_path: Path, run, one_line_error) -> None:
    url = str(db.url)
    code, out, err = run("participants", "add", "C01", "--study", "driving", "--url", url)
    assert code == 0, err
    old = next(x for x in out.splitlines() if x.startswith("resume token: ")).split(": ")[1]
    code, out, err = run("participants", "reissue", "C01", "--url", url)
    assert code == 0, err
    new = out.strip().splitlines()[-1].split("?token=")[1]
    assert study_sessions.session_id_for_token(db, old) is None and study_sessions.session_id_for_token(db, new) is not None
    code, out, _ = run("participants", "list", "--url", url)
    assert code == 0 and old not in out and new not in out and "?token=" not in out
    one_line_error(run("participants", "reissue", "C99", "--url", url), "unknown participant code 'C99'")


def test_key_file_is_private_beside_the_database(db, tmp_path: Path) -> None:
    key = tmp_path / "study.sqlite.token-key"
    assert key.is_file() and stat.S_IMODE(key.stat().st_mode) == 0o600
    assert len(key.read_text().strip()) >= tokens.MIN_KEY_CHARS


def test_key_from_the_environment(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv(tokens.ENV_KEY, "k" * 40)
    engine = init_db(f"sqlite:///{tmp_path / 'env.sqlite'}")
    enrollment.ensure_study(engine, "driving", "t", ["pecan", "aprel"], now=utcnow())
    reg = enrollment.register_participant(engine, "E01", "driving", now=utcnow())
    assert not (tmp_path / "env.sqlite.token-key").exists()
    with session_scope(engine, read_only=True) as s:
        stored = s.scalar(select(Session.token))
    assert stored == hmac.new(b"k" * 40, reg.token.encode(), hashlib.sha256).hexdigest()
    monkeypatch.setenv(tokens.ENV_KEY, "too-short")
    with pytest.raises(ValueError, match="PECAN_STUDY_TOKEN_KEY must be at least 32 characters"):
        study_sessions.session_id_for_token(engine, reg.token)
    engine.dispose()


def test_migration_hashes_clear_tokens_and_old_links_keep_working(tmp_path: Path) -> None:
    from alembic import command

    url = f"sqlite:///{tmp_path / 'old.sqlite'}"
    engine = make_engine(url)
    command.upgrade(alembic_config(engine), "0001")  # a database of the release before hashing
    clear = "an-old-clear-token-of-32-chars-x"
    with engine.begin() as c:
        c.execute(text("INSERT INTO studies (id, title, conditions, protocol_version, created_at) "
                       "VALUES ('driving', 't', '[\"pecan\", \"aprel\"]', '1', '2026-01-01 00:00:00')"))
        c.execute(text("INSERT INTO participants (id, code, created_at, withdrawn) VALUES (1, 'O01', '2026-01-01', 0)"))
        c.execute(text("INSERT INTO sessions (id, participant_id, study_id, enrollment_index, order_index, "
                       "condition_order, status, token, seed, created_at, simulated) VALUES (1, 1, 'driving', 0, 0, "
                       "'[\"pecan\", \"aprel\"]', 'registered', :t, 1, '2026-01-01', 0)"), {"t": clear})
    engine.dispose()
    engine = init_db(url)  # migrates to head
    with session_scope(engine, read_only=True) as s:
        stored = s.scalar(select(Session.token))
    assert stored != clear and stored == tokens.hash_token(engine, clear)
    assert study_sessions.session_id_for_token(engine, clear) == 1
    engine.dispose()
    assert clear.encode() not in (tmp_path / "old.sqlite").read_bytes()


# ------------------------------------------------------------------ the app


@pytest.fixture()
def app_db(tmp_path: Path, monkeypatch):
    url = f"sqlite:///{tmp_path / 'app.sqlite'}"
    monkeypatch.setenv("PECAN_STUDY_DB_URL", url)
    monkeypatch.setenv(dev.ENV, FAKES_APP)
    monkeypatch.setenv("PECAN_STUDY_ADMIN_PASSWORD", "secret-pw-0123")
    monkeypatch.setenv("PECAN_STUDY_ADMIN_HASH_FILE", str(tmp_path / "admin.hash"))
    dev.clear_cache()
    auth.BAD_TOKENS.reset()
    engine = init_db(url)
    for sid in ("driving",):
        p = load_protocol(sid)
        enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    yield engine
    dev.clear_cache()
    engine.dispose()


def _app(token: str | None = None) -> AppTest:
    at = AppTest.from_file(MAIN, default_timeout=60)
    if token:
        at.query_params["token"] = token
    return at.run()


def test_old_link_gets_the_unknown_link_page_also_in_an_open_tab(app_db) -> None:
    reg = enrollment.register_participant(app_db, "A01", "driving", now=utcnow())
    open_tab = _app(reg.token)
    assert not open_tab.exception and open_tab.button(key="consent_go")
    new = enrollment.reissue_token(app_db, "A01", now=utcnow())
    for at in (open_tab.run(), _app(reg.token)):
        assert not at.exception
        assert any("link is not valid" in e.value for e in at.error), [e.value for e in at.error]
        assert not at.button  # nothing to act on
    at = _app(new)
    assert not at.exception and at.button(key="consent_go")


def test_console_shows_the_link_once_and_reissues_it(app_db) -> None:
    at = _app()
    at.text_input(key="admin_pw").input("secret-pw-0123")
    next(b for b in at.button if b.label == "Log in").click().run()
    at.selectbox(key="study").set_value("driving").run()
    at.text_input(key="new_code").input("C01")
    next(b for b in at.button if b.label == "Register").click().run()
    first = "".join(c.value for c in at.code)
    assert "?token=" in first
    token = first.split("?token=")[1].strip()
    assert study_sessions.session_id_for_token(app_db, token) is not None
    at.button(key="reissue-C01").click().run()
    assert not at.exception
    second = "".join(c.value for c in at.code)
    new = second.split("?token=")[1].strip()
    assert new != token
    assert study_sessions.session_id_for_token(app_db, token) is None
    assert study_sessions.session_id_for_token(app_db, new) is not None
    fresh = _app()  # another browser session: the link is not shown again
    fresh.text_input(key="admin_pw").input("secret-pw-0123")
    next(b for b in fresh.button if b.label == "Log in").click().run()
    fresh.selectbox(key="study").set_value("driving").run()
    assert "?token=" not in "".join(c.value for c in fresh.code)
    assert any("keeps only a hash" in c.value for c in fresh.caption)
