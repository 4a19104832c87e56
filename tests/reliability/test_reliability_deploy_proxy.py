"""The app behind the documented nginx (issue 33, items 2 and 6), with real processes.

The nginx block of docs/deploy.md is run as written, with three test changes: a plain-HTTP port
instead of the certificate, the test's one app server as the upstream, and nginx's realip module
taking each browser's "internet address" from a test header (so that several Chromium contexts on
this machine are several clients to nginx). Before: every client had the proxy's address, so 11
invalid links from one browser blocked everybody's valid link for a minute, and the anonymous
study link registered 10 participants per 10 minutes in total; nginx logged `?token=`.
"""

from __future__ import annotations

import asyncio
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from study_fakes import FAKES_APP

ROOT = Path(__file__).resolve().parents[2]
NGINX = shutil.which("nginx") or "/usr/sbin/nginx"
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-gpu", "--disable-component-update",
        "--disable-sync", "--no-first-run"]
CLIENT_HEADER = "X-Test-Client"

pytestmark = [
    pytest.mark.slow, pytest.mark.browser,  # one server, nginx and ~25 page loads: ~1-2 min
    pytest.mark.skipif(not Path(NGINX).exists(), reason="nginx is not installed (apt-get install nginx-light)"),
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian's chromium is not installed"),
]


def _servers_module():  # noqa: ANN202
    import importlib.util
    import sys

    if "pecan_run_servers" in sys.modules:
        return sys.modules["pecan_run_servers"]
    spec = importlib.util.spec_from_file_location("pecan_run_servers", ROOT / "scripts" / "run_servers.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["pecan_run_servers"] = module
    spec.loader.exec_module(module)
    return module


def documented_site() -> str:
    """The nginx block of docs/deploy.md, unindented."""
    text = (ROOT / "docs" / "deploy.md").read_text()
    block = re.search(r"```nginx\n(.*?)\n\s*```", text, re.S).group(1)
    return "\n".join(line[3:] if line.startswith("   ") else line for line in block.splitlines())


def _sub(pattern: str, repl: str, text: str, flags: int = 0) -> str:
    out, n = re.subn(pattern, repl, text, flags=flags)
    assert n >= 1, f"docs/deploy.md's nginx block no longer has {pattern!r}: update this test"
    return out


def site_for_test(app_port: int, port: int, logs: Path) -> str:
    """The documented site adapted for this test (each change asserted to apply)."""
    site = documented_site()
    site = _sub(r"server \{\n\s*listen 80;.*?\n\}\n", "", site, re.S)  # the redirect to https
    site = _sub(r"listen 443 ssl http2;", f"listen 127.0.0.1:{port};", site)
    site = _sub(r"\s*ssl_certificate\s.*?;", "", site)
    site = _sub(r"\s*ssl_certificate_key\s.*?;", "", site)
    site = _sub(r"server 127\.0\.0\.1:8601 [^;]*;", f"server 127.0.0.1:{app_port};", site)
    site = _sub(r"\s*server 127\.0\.0\.1:8602 [^;]*;", "", site)
    site = _sub(r"/var/log/nginx/", f"{logs}/", site)
    # a browser's address on the internet, as nginx would see it: from the test's header
    site = _sub(r"(server_name study\.lab\.example;)(?!.*server_name)",
                rf"\1\n    set_real_ip_from 127.0.0.1;\n    real_ip_header {CLIENT_HEADER};", site, re.S)
    return site


def nginx_conf(site: str, work: Path) -> str:
    temp = "\n".join(f"    {kind}_temp_path {work}/{kind};" for kind in
                     ("client_body", "proxy", "fastcgi", "uwsgi", "scgi"))
    return (f"daemon off;\nuser root;\nworker_processes 1;\npid {work}/nginx.pid;\nerror_log {work}/main-error.log;\n"
            f"events {{ worker_connections 256; }}\nhttp {{\n{temp}\n    access_log {work}/default-access.log;\n"
            f"{site}\n}}\n")


def _wait_http(url: str, timeout: float = 60.0) -> None:
    import urllib.request

    deadline = time.monotonic() + timeout
    while True:
        try:
            urllib.request.urlopen(url, timeout=2)
            return
        except OSError:
            assert time.monotonic() < deadline, f"{url} did not answer"
            time.sleep(0.2)


async def _visit(browser, base: str, query: str, client: str, expect: str, ctx=None) -> str:  # noqa: ANN001
    """Open `base/?query` as `client` (in `ctx`, else a context of its own) and wait for `expect`."""
    own = ctx is None
    ctx = ctx or await browser.new_context(extra_http_headers={CLIENT_HEADER: client})
    page = await ctx.new_page()
    await page.goto(f"{base}/?{query}")
    try:
        await page.get_by_text(expect).first.wait_for(timeout=120000)
    except Exception:
        print("PAGE", page.url, (await page.inner_text("body"))[:600])
        raise
    url = page.url
    await (ctx.close() if own else page.close())
    return url


def test_behind_nginx_each_client_has_its_own_limits_and_no_token_is_logged(tmp_path: Path, clean_env) -> None:
    from playwright.async_api import async_playwright

    from db import enrollment, study_links
    from db.models import utcnow
    from db.session import init_db, session_scope

    rs = _servers_module()
    db = tmp_path / "study.sqlite"
    url = f"sqlite:///{db}"
    engine = init_db(url)
    enrollment.ensure_study(engine, "driving", "t", ["pecan", "aprel"], now=utcnow())
    token = enrollment.register_participant(engine, "P01", "driving", now=utcnow()).token
    link = study_links.open_study_link(engine, "driving", now=utcnow())
    env = dict(clean_env, PECAN_STUDY_RESOURCES=FAKES_APP, PECAN_STUDY_ADMIN_PASSWORD="proxy-test-password",
               PECAN_STUDY_ADMIN_HASH_FILE=str(tmp_path / "h"), PECAN_STUDY_WORKERS="0", PYTHONPATH=str(ROOT))
    app = rs.start_server(rs.free_port(), url, str(tmp_path / "models"), env, log=tmp_path / "app.log")
    logs, work = tmp_path / "logs", tmp_path / "nginx"
    logs.mkdir(), work.mkdir()
    port = rs.free_port()
    (work / "nginx.conf").write_text(nginx_conf(site_for_test(app.port, port, logs), work))
    check = subprocess.run([NGINX, "-t", "-c", str(work / "nginx.conf")], capture_output=True, text=True)
    assert check.returncode == 0, check.stderr
    proxy = subprocess.Popen([NGINX, "-c", str(work / "nginx.conf")], stderr=subprocess.PIPE)
    base = f"http://127.0.0.1:{port}"
    try:
        app.wait(180)
        _wait_http(f"{base}/_stcore/health")

        async def run() -> None:
            async with async_playwright() as pw:
                browser = await pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
                attacker = "203.0.113.66"
                ctx = await browser.new_context(extra_http_headers={CLIENT_HEADER: attacker})
                # 10 invalid links at once (the limit's window is a minute: a loaded machine loads pages slowly)
                await asyncio.gather(*(_visit(browser, base, f"token=bogus-{i:02d}-xxxxxxxx", attacker,
                                              "This participant link is not valid", ctx) for i in range(10)))
                await _visit(browser, base, "token=bogus-10-xxxxxxxx", attacker, "Too many invalid participant links", ctx)
                await ctx.close()
                # another client's valid link opens (before: refused, every client being 127.0.0.1)
                await _visit(browser, base, f"token={token}", "198.51.100.7", "I have read the information above")
                # an online panel: 12 participants from 12 addresses all register (before: the 11th was refused)
                for i in range(12):
                    moved = await _visit(browser, base, f"study=driving&join={link.join_key}", f"198.51.100.{20 + i}",
                                         "I have read the information above")
                    assert "token=" in moved
                await browser.close()

        asyncio.run(run())
    finally:
        proxy.terminate()
        proxy.wait(30)
        app.stop()
    with session_scope(engine, read_only=True) as s:
        from sqlalchemy import func, select

        from db import models as m

        assert s.scalar(select(func.count()).select_from(m.Session)) == 13
    engine.dispose()
    access = (logs / "pecan.access.log").read_text()
    assert "GET /" in access and "203.0.113.66" in access  # the site's log is the one in use
    written = access + (logs / "pecan.error.log").read_text() + (work / "default-access.log").read_text()
    assert token not in written and "token=" not in written and link.join_key not in written
    app_log = (tmp_path / "app.log").read_text()  # the app server's own output
    assert "Traceback" not in app_log and token not in app_log and link.join_key not in app_log
