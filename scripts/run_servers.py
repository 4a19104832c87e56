#!/usr/bin/env python3
"""Start the several-servers layout locally: one PostgreSQL, N study app servers on it.

    .venv/bin/python scripts/run_servers.py --servers 2 --base-port 8601       # throwaway PostgreSQL
    .venv/bin/python scripts/run_servers.py --servers 2 --db-url postgresql+psycopg://u:pw@host/db
    PECAN_STUDY_RESOURCES=tests/study/fakes.py:app_resources .venv/bin/python scripts/run_servers.py  # dry run

Each server is `scripts/run_app.sh` on its own port (8601, 8602, …) with the same
`PECAN_STUDY_DB_URL` and `PECAN_STUDY_MODELS_DIR` (the shared model store); every other
`PECAN_STUDY_*` variable is passed through. Without `--db-url` a throwaway PostgreSQL cluster is
made with Debian's server binaries (`/usr/lib/postgresql/*/bin`, or `--pg-bin`) in a temp folder,
on a free port, with a link-token key file beside it (`PECAN_STUDY_TOKEN_KEY_FILE`, unless a key
is configured), and deleted on exit. With `--db-url` the key must be configured
(PECAN_STUDY_TOKEN_KEY or PECAN_STUDY_TOKEN_KEY_FILE: the same for every process on that database).

Failover: a server that dies (a crash, the OOM killer) is reported on stderr and restarted on its
port while the others keep serving; one that dies RESTART_LIMIT times within RESTART_WINDOW_S is
reported and left stopped (`--no-restart`: never restarted). The database is never stopped or
deleted while any server lives; everything stops on Ctrl-C or SIGTERM, or once no server is left.
docs/deploy.md puts a reverse proxy in front for a real study; the tests and
benchmarks/speed/bench_multiserver.py import this file for the same layout (`start_postgres`,
`start_server`).
"""

from __future__ import annotations

import argparse
import glob
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def find_pg_bin(explicit: Optional[str] = None) -> Optional[Path]:
    """The folder with initdb/pg_ctl: `explicit`, else PATH, else the newest Debian one."""
    candidates = [explicit] if explicit else []
    if not explicit:
        which = shutil.which("initdb")
        candidates += [str(Path(which).resolve().parent)] if which else []  # /usr/local/bin links
        candidates += sorted(glob.glob("/usr/lib/postgresql/*/bin"), key=lambda p: int(p.split("/")[-2]), reverse=True)
    for folder in candidates:
        if (Path(folder) / "initdb").is_file() and (Path(folder) / "pg_ctl").is_file():
            return Path(folder)
    return None


@dataclass
class Postgres:
    """A throwaway PostgreSQL cluster (as the `postgres` user when run as root)."""

    bin: Path
    dir: Path = field(default_factory=lambda: Path(tempfile.mkdtemp(prefix="pecan-servers-pg-")))
    port: int = 0

    def _run(self, tool: str, *args: str) -> None:
        cmd = [str(self.bin / tool), *args]
        if os.geteuid() == 0:
            cmd = ["runuser", "-u", "postgres", "--", *cmd]
        done = subprocess.run(cmd, capture_output=True, text=True, cwd=self.dir, timeout=120)
        if done.returncode != 0:
            raise RuntimeError(f"{tool} failed ({done.returncode}): {done.stderr.strip()}")

    def start(self) -> "Postgres":
        if os.geteuid() == 0:  # initdb refuses root
            if subprocess.run(["id", "postgres"], capture_output=True).returncode != 0:
                subprocess.run(["useradd", "--system", "--no-create-home", "--shell", "/usr/sbin/nologin", "postgres"],
                               check=True, capture_output=True)
            shutil.chown(self.dir, "postgres", "postgres")
        self._run("initdb", "-D", str(self.dir / "data"), "-U", "postgres", "-A", "trust", "-E", "UTF8",
                  "--locale=C", "--no-sync")
        self.port = free_port()
        self._run("pg_ctl", "-D", str(self.dir / "data"), "-l", str(self.dir / "log"), "-w", "-t", "60", "-o",
                  f"-c listen_addresses=127.0.0.1 -p {self.port} -k {self.dir} -c max_connections=100", "start")
        try:
            import psycopg

            with psycopg.connect(host="127.0.0.1", port=self.port, user="postgres", dbname="postgres",
                                 autocommit=True) as conn:
                conn.execute("CREATE DATABASE pecan")
        except Exception:
            self.stop()
            raise
        return self

    @property
    def url(self) -> str:
        """SQLAlchemy URL of the `pecan` database."""
        return f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/pecan"

    def stop(self) -> None:
        """Stop the server and delete its folder."""
        try:
            self._run("pg_ctl", "-D", str(self.dir / "data"), "-m", "fast", "-w", "stop")
        finally:
            shutil.rmtree(self.dir, ignore_errors=True)


def start_postgres(pg_bin: Optional[str] = None) -> Postgres:
    """A started throwaway cluster with an empty `pecan` database (RuntimeError without binaries)."""
    found = find_pg_bin(pg_bin)
    if found is None:
        raise RuntimeError("no PostgreSQL server binaries (initdb, pg_ctl) found: install Debian's `postgresql` "
                           "(scripts/sysdeps.sh), pass --pg-bin, or give --db-url")
    return Postgres(found).start()


@dataclass
class AppServer:
    """One study app process (`scripts/run_app.sh`) on `port`."""

    port: int
    proc: subprocess.Popen

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def healthy(self) -> bool:
        try:
            return urllib.request.urlopen(f"{self.url}/_stcore/health", timeout=2).read() == b"ok"
        except OSError:
            return False

    def wait(self, timeout_s: float = 90.0) -> "AppServer":
        """Until the health check answers (RuntimeError after `timeout_s` or if the process ended)."""
        deadline = time.time() + timeout_s
        while time.time() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"the app on port {self.port} exited with code {self.proc.returncode}")
            if self.healthy():
                return self
            time.sleep(0.3)
        raise RuntimeError(f"the app on port {self.port} did not answer its health check within {timeout_s:.0f} s")

    def kill(self) -> None:
        """SIGKILL the server and its worker processes (a crash, for the fault tests)."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()

    def stop(self) -> None:
        """SIGTERM, then SIGKILL after 10 s."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.kill()


def start_server(port: int, db_url: str, models_dir: Optional[str] = None, env: Optional[dict[str, str]] = None,
                 log: Optional[Path] = None, inherit_output: bool = False) -> AppServer:
    """Start (not wait for) one app server on `port` using `db_url` and the model store `models_dir`
    (output to `log`, else this process's terminal with `inherit_output`, else nowhere)."""
    e = dict(os.environ if env is None else env, PORT=str(port), PY=sys.executable, PECAN_STUDY_DB_URL=db_url)
    if models_dir:
        e["PECAN_STUDY_MODELS_DIR"] = models_dir
    out = open(log, "ab") if log else (None if inherit_output else subprocess.DEVNULL)
    proc = subprocess.Popen(["bash", str(ROOT / "scripts" / "run_app.sh")], env=e, cwd=ROOT, stdout=out,
                            stderr=subprocess.STDOUT, start_new_session=True)
    return AppServer(port, proc)


RESTART_LIMIT = 3  # deaths of one server within RESTART_WINDOW_S before it is left stopped
RESTART_WINDOW_S = 60.0


def _say(message: str) -> None:
    print(f"run_servers: {message}", file=sys.stderr, flush=True)


class _Stop(Exception):
    """SIGTERM: stop everything like Ctrl-C."""


def _on_sigterm(_signum: int, _frame: object) -> None:
    raise _Stop()


def supervise(servers: list[AppServer], restart: Callable[[AppServer], AppServer], *, restarts: bool = True,
              poll_s: float = 1.0, clock: Callable[[], float] = time.monotonic) -> int:
    """Watch `servers` until none is left: a dead one is reported and (with `restarts`) replaced by
    `restart(dead)` while the others keep serving; RESTART_LIMIT deaths within RESTART_WINDOW_S
    leave it stopped. Returns 1 when every server is gone (Ctrl-C / SIGTERM raise through)."""
    deaths: dict[int, list[float]] = {s.port: [] for s in servers}
    live = list(servers)
    while live:
        time.sleep(poll_s)
        for i, s in enumerate(list(live)):
            code = s.proc.poll()
            if code is None:
                continue
            others = [o.port for o in live if o is not s and o.proc.poll() is None]
            serving = f"still serving: {', '.join(map(str, others))}" if others else "no server left"
            now = clock()
            deaths[s.port] = [t for t in deaths[s.port] if now - t < RESTART_WINDOW_S] + [now]
            if restarts and len(deaths[s.port]) < RESTART_LIMIT:
                _say(f"the server on port {s.port} (pid {s.proc.pid}) exited with code {code}; restarting it ({serving})")
                try:
                    new = restart(s).wait()
                except RuntimeError as exc:
                    _say(f"the server on port {s.port} did not come back: {exc}")
                    new = None
                if new is not None:
                    live[live.index(s)] = new
                    servers[servers.index(s)] = new
                    _say(f"server {new.url} is back (pid {new.proc.pid})")
                    continue
            else:
                why = "" if not restarts else f" ({len(deaths[s.port])} times in {RESTART_WINDOW_S:.0f} s)"
                _say(f"the server on port {s.port} (pid {s.proc.pid}) exited with code {code}{why}; "
                     f"left stopped ({serving})")
            live.remove(s)
    _say("no server left")
    return 1


def main(argv: Optional[list[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--servers", type=int, default=2, help="number of app servers (default 2)")
    ap.add_argument("--base-port", type=int, default=8601, help="port of the first server; the others follow")
    ap.add_argument("--db-url", help="an existing database (default: a throwaway PostgreSQL cluster)")
    ap.add_argument("--pg-bin", help="folder of initdb/pg_ctl for the throwaway cluster")
    ap.add_argument("--models-dir", default=os.environ.get("PECAN_STUDY_MODELS_DIR"),
                    help="the shared model store (default $PECAN_STUDY_MODELS_DIR, else data/models)")
    ap.add_argument("--no-restart", action="store_true", help="report a server that dies, do not restart it")
    ap.add_argument("--log-dir", help="write each server's output to DIR/server-PORT.log (default: this terminal)")
    args = ap.parse_args(argv)
    if args.servers < 1:
        ap.error(f"--servers must be at least 1, got {args.servers}")
    keyed = os.environ.get("PECAN_STUDY_TOKEN_KEY") or os.environ.get("PECAN_STUDY_TOKEN_KEY_FILE")
    if args.db_url and not keyed:
        ap.error("--db-url needs the link-token key every server of that database shares: set "
                 "PECAN_STUDY_TOKEN_KEY (or PECAN_STUDY_TOKEN_KEY_FILE); see docs/deploy.md")
    signal.signal(signal.SIGTERM, _on_sigterm)
    pg = None if args.db_url else start_postgres(args.pg_bin)
    url = args.db_url or pg.url
    if pg is not None and not keyed:  # the throwaway database's key lives and dies with it
        os.environ["PECAN_STUDY_TOKEN_KEY_FILE"] = str(pg.dir / "token.key")
    servers: list[AppServer] = []
    try:
        if pg is not None:
            sys.path.insert(0, str(ROOT))
            from db.session import init_db  # migrate once before the servers race to

            init_db(url).dispose()
        # the experimenter password (generated and printed once here, not by N servers racing) and
        # the start-up checks (the token key against this database) before any server starts
        subprocess.run([sys.executable, "-m", "study.app.auth"], cwd=ROOT, check=True,
                       env=dict(os.environ, PECAN_STUDY_DB_URL=url))
        log_dir = Path(args.log_dir) if args.log_dir else None
        if log_dir:
            log_dir.mkdir(parents=True, exist_ok=True)

        def start(port: int) -> AppServer:
            log = log_dir / f"server-{port}.log" if log_dir else None
            return start_server(port, url, args.models_dir, log=log, inherit_output=log is None)

        servers = [start(args.base_port + i) for i in range(args.servers)]
        for s in servers:
            s.wait()
            print(f"server {s.url} pid {s.proc.pid} (participants: {s.url}/?token=…)", flush=True)
        print(f"database {url}; Ctrl-C stops everything", flush=True)
        return supervise(servers, lambda dead: start(dead.port), restarts=not args.no_restart)
    except (KeyboardInterrupt, _Stop):
        return 0
    except (RuntimeError, subprocess.CalledProcessError) as exc:
        _say(f"error: {exc}")
        return 1
    finally:
        for s in servers:
            s.stop()
        if pg is not None:  # every server has stopped: nothing serves from it any more
            pg.stop()


if __name__ == "__main__":
    sys.exit(main())
