"""`scripts/run_servers.py` as a supervisor (issue 33, item 3), with real processes.

It used to stop every server, and delete its throwaway PostgreSQL with all rows, as soon as one
server died. Now the others keep serving, the dead one is reported and restarted on its port, the
database is untouched while any server lives, and a server killed outright leaves no workers.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import psutil
import pytest

from study_fakes import FAKES_APP

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "run_servers.py"

pytestmark = [pytest.mark.postgres, pytest.mark.slow]  # two Streamlit servers, one restarted: ~1 min


def _healthy(port: int) -> bool:
    try:
        return urllib.request.urlopen(f"http://127.0.0.1:{port}/_stcore/health", timeout=2).read() == b"ok"
    except OSError:
        return False


class _Lines:
    """The supervisor's output, read in a thread; `wait_for(pattern)` blocks until a line matches."""

    def __init__(self, stream) -> None:  # noqa: ANN001
        self.lines: list[str] = []
        self._cond = threading.Condition()
        threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream) -> None:  # noqa: ANN001
        for line in stream:
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()

    def wait_for(self, pattern: str, timeout: float = 180.0) -> re.Match:
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for line in self.lines:
                    if (m := re.search(pattern, line)):
                        return m
                left = deadline - time.monotonic()
                assert left > 0, f"no line matching {pattern!r} in:\n" + "\n".join(self.lines)
                self._cond.wait(left)


def _free_ports(n: int) -> int:
    """A base port with `n` consecutive free ports after it."""
    import socket

    for base in range(18601, 19600, 10):
        ok = True
        for p in range(base, base + n):
            with socket.socket() as s:
                try:
                    s.bind(("127.0.0.1", p))
                except OSError:
                    ok = False
        if ok:
            return base
    raise RuntimeError("no free ports")


def test_one_of_two_servers_dies_the_other_serves_and_it_is_restarted(deploy_pg, tmp_path: Path, clean_env) -> None:
    from db import enrollment, study_sessions
    from db.models import utcnow
    from db.session import init_db

    url = deploy_pg.create_database()
    key = "s" * 48
    env = dict(clean_env, PYTHONPATH=str(ROOT), PECAN_STUDY_RESOURCES=FAKES_APP, PECAN_STUDY_WORKERS="1",
               PECAN_STUDY_ADMIN_PASSWORD="run-servers-test-pw", PECAN_STUDY_TOKEN_KEY=key)
    os.environ["PECAN_STUDY_TOKEN_KEY"] = key
    engine = init_db(url)
    enrollment.ensure_study(engine, "driving", "t", ["pecan", "aprel"], now=utcnow())
    token = enrollment.register_participant(engine, "R01", "driving", now=utcnow()).token
    base = _free_ports(2)
    sup = subprocess.Popen([sys.executable, str(SCRIPT), "--servers", "2", "--base-port", str(base), "--db-url", url,
                            "--models-dir", str(tmp_path / "models"), "--log-dir", str(tmp_path / "logs")],
                           env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                           start_new_session=True)
    out = _Lines(sup.stdout)
    try:
        first = out.wait_for(rf"server http://127.0.0.1:{base} pid (\d+)")
        out.wait_for(rf"server http://127.0.0.1:{base + 1} pid (\d+)")
        out.wait_for("Ctrl-C stops everything")
        victim = psutil.Process(int(first.group(1)))
        victim.send_signal(signal.SIGKILL)  # a crash: no clean-up runs in the server
        out.wait_for(rf"port {base} \(pid {victim.pid}\) exited with code -9; restarting it \(still serving: {base + 1}\)")
        assert _healthy(base + 1) and sup.poll() is None  # the other one served throughout
        back = out.wait_for(rf"server http://127.0.0.1:{base} is back \(pid (\d+)\)")
        assert int(back.group(1)) != victim.pid and _healthy(base)
        assert study_sessions.session_id_for_token(engine, token) is not None  # the data is where it was
        # SIGTERM (systemd stop): every server stops, the supervisor exits 0, the database stays
        sup.send_signal(signal.SIGTERM)
        assert sup.wait(60) == 0
        assert not _healthy(base) and not _healthy(base + 1)
        assert study_sessions.session_id_for_token(engine, token) is not None
    finally:
        if sup.poll() is None:
            os.killpg(sup.pid, signal.SIGKILL)
        engine.dispose()
        os.environ.pop("PECAN_STUDY_TOKEN_KEY", None)
        deploy_pg.drop_database(url)


def test_a_server_that_keeps_dying_is_reported_and_left_stopped() -> None:
    """The supervision loop alone: restarts stop after RESTART_LIMIT deaths in the window."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("pecan_run_servers", SCRIPT)
    rs = sys.modules.get("pecan_run_servers") or importlib.util.module_from_spec(spec)
    if "pecan_run_servers" not in sys.modules:
        sys.modules["pecan_run_servers"] = rs
        spec.loader.exec_module(rs)

    class Fake:
        def __init__(self, port: int, code) -> None:  # noqa: ANN001
            self.port, self.url = port, f"http://127.0.0.1:{port}"
            self.proc = type("P", (), {"poll": lambda _self: code, "pid": 1000 + port, "returncode": code})()

        def wait(self) -> "Fake":
            return self

    dying = Fake(1, 1)
    restarts = []

    def restart(dead):  # noqa: ANN001, ANN202
        restarts.append(dead.port)
        return Fake(dead.port, 1)  # dies again at once

    assert rs.supervise([dying], restart, poll_s=0.0) == 1
    assert restarts == [1] * (rs.RESTART_LIMIT - 1)
    assert rs.supervise([Fake(2, 1)], restart, restarts=False, poll_s=0.0) == 1
    assert restarts == [1] * (rs.RESTART_LIMIT - 1)
