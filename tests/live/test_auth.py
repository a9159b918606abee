"""Authentication of the live service (issue 11): where the token may come from and where it is accepted.

- the token comes from ``--token``, ``--token-file`` or ``$ERGOCAP_TOKEN``; a blank, short
  or spaced one is refused before the service starts;
- ``?token=`` opens the dashboard page only, and is exchanged there for a session
  cookie; ``/metrics``, the API and POSTs refuse it; POSTs refuse the cookie too;
- the WebSocket refuses a page of another origin and a non-loopback ``Host``;
- a request body is limited while it streams in (measured on a real server's memory).
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from ergocap.errors import ConfigError
from ergocap.service import ServiceSettings, create_app
from ergocap.service.settings import MIN_TOKEN_CHARS

from .test_service import EX, ListSource, _drinking_packets

TOKEN = "a-token-of-some-length-0042"
H = {"Authorization": f"Bearer {TOKEN}"}


def _settings(**kw):
    kw.setdefault("token", TOKEN)
    kw.setdefault("allowed_hosts", ("testserver",))
    return ServiceSettings(suit=EX / "suit.toml", source="test", **kw)


@pytest.mark.parametrize("bad", ["", " ", "short", "x" * (MIN_TOKEN_CHARS - 1), " " + "y" * 20, "has space" * 3,
                                 "tab\tin" + "z" * 20])
def test_blank_short_or_spaced_tokens_are_refused(bad):
    with pytest.raises(ConfigError, match="token"):
        _settings(token=bad).resolved_token()


def test_token_from_file_then_environment(tmp_path, monkeypatch):
    f = tmp_path / "token"
    f.write_text("from-a-file-0123456789\n")
    monkeypatch.setenv("ERGOCAP_TOKEN", "from-the-environment-42")
    assert _settings(token=None, token_file=f).resolved_token() == "from-a-file-0123456789"
    assert _settings(token=None).resolved_token() == "from-the-environment-42"
    monkeypatch.setenv("ERGOCAP_TOKEN", "tiny")
    with pytest.raises(ConfigError, match="ERGOCAP_TOKEN"):
        _settings(token=None).resolved_token()
    monkeypatch.delenv("ERGOCAP_TOKEN")
    assert len(_settings(token=None).resolved_token()) >= MIN_TOKEN_CHARS  # random, made up
    with pytest.raises(ConfigError, match="token file"):
        _settings(token=None, token_file=tmp_path / "missing").resolved_token()
    (tmp_path / "empty").write_text("\n")
    with pytest.raises(ConfigError, match="empty"):
        _settings(token=None, token_file=tmp_path / "empty").resolved_token()


def test_cli_serve_refuses_a_blank_token_before_starting(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from ergocap.cli.main import app

    monkeypatch.delenv("ERGOCAP_TOKEN", raising=False)
    (tmp_path / "tok").write_text("   \n")
    for args in (["--token", " "], ["--token", "short"], ["--token-file", str(tmp_path / "tok")]):
        r = CliRunner().invoke(app, ["serve", "--suit", str(EX / "suit.toml"), "--source", "sim:1", "--port", "0", *args])
        assert r.exit_code == 3 and "token" in r.output and r.exception is None or isinstance(r.exception, SystemExit), \
            (args, r.output)
        assert "Traceback" not in r.output


def test_query_token_opens_the_page_only_and_posts_need_the_header():
    rec, pk = _drinking_packets(50)
    src = ListSource(pk)
    src.recording = rec
    app = create_app(_settings(), source=src)
    with TestClient(app) as c:
        for path in ("/metrics", "/api/workers", "/api/model", "/api/stats", "/api/alerts"):
            assert c.get(path, params={"token": TOKEN}).status_code == 401, path
            assert c.get(path, headers=H).status_code == 200, path
        post = "/api/workers/w1/calibration/start"
        assert c.post(post, params={"token": TOKEN}).status_code == 401
        # The page: the query token is exchanged for a cookie and leaves the address.
        r = c.get("/dashboard/", params={"token": TOKEN}, follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"] == "/dashboard/"
        cookie = r.headers["set-cookie"]
        assert "HttpOnly" in cookie and "SameSite=strict" in cookie.replace("Strict", "strict") and TOKEN not in cookie
        page = c.get("/dashboard/")  # by the cookie now
        assert page.status_code == 200 and "?token=" not in page.text
        assert c.get("/api/workers").status_code == 200  # GET by the cookie
        assert c.get("/metrics").status_code == 200
        assert c.post(post).status_code == 401  # a POST by the cookie alone: refused (CSRF)
        assert c.post(post, headers=H).status_code in (200, 404)
        assert c.get("/dashboard/", params={"token": "wrong-token-xxxxxxxx"}, cookies={}).status_code in (200, 401)
    with TestClient(app) as fresh:  # no cookie: a wrong query token is refused, the root too
        assert fresh.get("/dashboard/", params={"token": "wrong-token-xxxxxxxx"}).status_code == 401
        assert fresh.get("/", follow_redirects=False).status_code == 401
        r = fresh.get("/", params={"token": TOKEN}, follow_redirects=False)
        assert r.status_code == 303 and "token" not in r.headers["location"]


def test_websocket_origin_and_host_checks():
    src = ListSource([])
    app = create_app(_settings(), source=src)
    with TestClient(app) as c:
        with c.websocket_connect("/ws", headers=H) as ws:  # a script: no Origin, the bearer header
            assert '"hello"' in ws.receive_text()
        with c.websocket_connect("/ws", headers={**H, "origin": "http://testserver"}) as ws:  # our own page
            assert '"hello"' in ws.receive_text()
        for bad in ({"origin": "http://evil.example"}, {"origin": "null"}):
            with pytest.raises(Exception):
                with c.websocket_connect("/ws", headers={**H, **bad}) as ws:
                    ws.receive_text()
    loop_only = create_app(_settings(allowed_hosts=None), source=ListSource([]))  # bound to loopback: Host checked
    with TestClient(loop_only) as c:
        with pytest.raises(Exception):
            with c.websocket_connect("/ws", headers=H) as ws:  # Host: testserver (a rebinding name)
                ws.receive_text()
        with c.websocket_connect("/ws", headers={**H, "host": "127.0.0.1:8000"}) as ws:
            assert '"hello"' in ws.receive_text()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _hwm_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    raise AssertionError("no VmHWM")


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc to read the server's memory")
def test_request_bodies_are_limited_while_streaming(tmp_path):
    """A 200 MB POST with the right token: refused at the limit, the server's peak memory barely moves."""
    import httpx

    port = _free_port()
    env = dict(os.environ, ERGOCAP_TOKEN=TOKEN)
    proc = subprocess.Popen([sys.executable, "-m", "ergocap", "serve", "--suit", str(EX / "suit.toml"), "--source",
                             "sim:1?realtime=0&duration=1", "--port", str(port)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        base = f"http://127.0.0.1:{port}"
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end:
            try:
                if httpx.get(f"{base}/health", timeout=0.5).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.2)
        time.sleep(0.5)
        before = _hwm_kb(proc.pid)
        url = f"{base}/api/workers/sim0/calibration/start"
        big = 200 * 1024 * 1024
        # Declared length above the limit: 413 before a byte of the body is read.
        with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
            s.sendall(f"POST /api/workers/sim0/calibration/start HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                      f"Authorization: Bearer {TOKEN}\r\nContent-Length: {big}\r\n\r\n".encode())
            assert s.recv(4096).split(b"\r\n", 1)[0].endswith(b"413 Request Entity Too Large")

        def chunks():
            block = b"x" * (1 << 20)
            for _ in range(big >> 20):
                yield block

        try:  # chunked, no length: refused once past the limit (the server may close mid-upload)
            r = httpx.post(url, headers=H, content=chunks(), timeout=30)
            assert r.status_code == 413
        except httpx.HTTPError:
            pass
        time.sleep(0.3)
        grown_mb = (_hwm_kb(proc.pid) - before) / 1024
        assert grown_mb < 40, f"peak memory grew by {grown_mb:.0f} MB on a 200 MB body"
        assert httpx.get(f"{base}/health", timeout=5).status_code == 200  # still serving
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
