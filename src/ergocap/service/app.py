"""The HTTP face of the live service: endpoints, authentication, the dashboard, the WebSocket.

``ergocap serve`` builds :class:`~ergocap.service.settings.ServiceSettings` and calls
:func:`create_app`; tests build the settings (and may inject a source object)
themselves. Routes only read and steer :class:`~ergocap.service.live_service.LiveService`.

Authentication (401 otherwise, on every endpoint but ``GET /health``):

- ``Authorization: Bearer <token>`` on any request;
- ``?token=<token>`` on the dashboard page only (``GET /`` and ``GET /dashboard/``): it
  is exchanged for a session cookie (HttpOnly, SameSite=Strict) and the browser is sent
  on to the page without the token in its address; never accepted on ``/metrics``, the
  API, the WebSocket or a POST;
- the session cookie on GET requests and the WebSocket (a POST needs the header, which
  the page's script sends: a cross-site form cannot);
- the WebSocket also refuses a page of another origin (``Origin``) and, bound to
  loopback, a ``Host`` that is not a loopback name (DNS rebinding).

Request bodies are limited while they stream in (``max_request_bytes``): a declared
``Content-Length`` above it is refused before anything is read, a chunked body once it
passes it.

Endpoints:

- ``GET /health`` — ``{"status": "ok"}``
- ``GET /metrics`` — Prometheus text
- ``GET /`` and ``GET /dashboard/…`` — the dashboard
- ``GET /api/model`` — segments, angle and point names, bones, zones, rules
- ``GET /api/workers``, ``GET /api/workers/{w}`` — state, exposure, coverage, scores
- ``GET /api/alerts`` — recent and active warnings
- ``GET|POST /api/workers/{w}/calibration[/start|/capture/{step}|/stop|/finish|/cancel]``
- ``WS /ws`` — frames at the display rate and warnings as they happen
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import hmac
import ipaddress
import json
import secrets
from pathlib import Path
from typing import Any
from urllib.parse import quote

from fastapi import Depends, FastAPI, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import HTMLResponse, JSONResponse, PlainTextResponse, RedirectResponse, Response

from ..errors import ErgocapError
from ..io.jsonable import jsonable
from ..live.calibration import CalibrationSession, calibration_steps
from ..live.types import Source
from .live_service import LiveService
from .settings import ServiceSettings

__all__ = ["create_app", "DASHBOARD_DIR"]

DASHBOARD_DIR = Path(__file__).with_name("dashboard")


def create_app(settings: ServiceSettings, source: Source | None = None, service: LiveService | None = None):
    """The FastAPI application.

    Parameters
    ----------
    settings : ServiceSettings
    source : Source, optional
        Injected instead of parsing ``settings.source``.
    service : LiveService, optional
        A prebuilt service (tests).

    Returns
    -------
    fastapi.FastAPI
        ``app.state.service`` is the :class:`LiveService`.
    """
    svc = service or LiveService(settings, source)

    @contextlib.asynccontextmanager
    async def lifespan(app):
        await svc.start()
        try:
            yield
        finally:
            await svc.stop()

    app = FastAPI(title="ergocap live", lifespan=lifespan, docs_url=None, redoc_url=None, openapi_url=None)
    app.state.service = svc
    token = svc.token
    # The cookie carries a value derived from the token, not the token: it opens the page,
    # the GET API and the WebSocket, never a POST.
    session = hmac.new(token.encode(), b"ergocap-dashboard-session", hashlib.sha256).hexdigest()
    limit = settings.max_request_bytes
    app.add_middleware(_BodyLimit, limit=limit)

    def _ok(given: str | None) -> bool:
        return bool(given) and secrets.compare_digest(given.encode(), token.encode())

    def _bearer(headers: Any) -> str | None:
        h = headers.get("authorization", "")
        return h[7:].strip() if h[:7].lower() == "bearer " else None

    def _cookie_ok(cookies: Any) -> bool:
        c = cookies.get(COOKIE)
        return bool(c) and secrets.compare_digest(c.encode(), session.encode())

    def _deny() -> HTTPException:
        return HTTPException(401, "missing or wrong token", headers={"WWW-Authenticate": "Bearer"})

    async def auth(request: Request) -> None:
        """GET: the bearer header or the session cookie."""
        if _ok(_bearer(request.headers)) or (request.method in ("GET", "HEAD") and _cookie_ok(request.cookies)):
            return
        raise _deny()

    async def auth_post(request: Request) -> None:
        """POST: the bearer header only (a cross-site form cannot send it)."""
        if not _ok(_bearer(request.headers)):
            raise _deny()

    def _page_auth(request: Request) -> str:
        """The dashboard page: header, cookie, or ``?token=`` (then exchanged for the cookie)."""
        if _ok(_bearer(request.headers)) or _cookie_ok(request.cookies):
            return "ok"
        if _ok(request.query_params.get("token")):
            return "exchange"
        raise _deny()

    def _with_cookie(resp: Response) -> Response:
        resp.set_cookie(COOKIE, session, httponly=True, samesite="strict", path="/")
        return resp

    async def body_json(request: Request) -> dict[str, Any]:
        parts, n = [], 0
        async for chunk in request.stream():  # streamed: a huge body stops at the limit, unread
            n += len(chunk)
            if n > limit:
                raise HTTPException(413, f"request body above {limit} bytes")
            parts.append(chunk)
        raw = b"".join(parts)
        if not raw:
            return {}
        try:
            d = json.loads(raw)
        except json.JSONDecodeError:
            raise HTTPException(400, "body is not JSON") from None
        if not isinstance(d, dict):
            raise HTTPException(400, "body must be a JSON object")
        return d

    guard = [Depends(auth)]
    guard_post = [Depends(auth_post)]

    @app.get("/health")
    async def health() -> dict[str, Any]:
        return {"status": "ok", "workers": len(svc.pipeline.workers), "source_done": svc.source_done,
                "source_error": svc.source_error}

    @app.get("/metrics", dependencies=guard)
    async def metrics() -> Response:
        return PlainTextResponse(svc.metrics_text(), media_type="text/plain; version=0.0.4")

    @app.get("/")
    async def root(request: Request) -> Response:
        how = _page_auth(request)
        resp = RedirectResponse("/dashboard/", status_code=303)
        return _with_cookie(resp) if how == "exchange" or _ok(_bearer(request.headers)) else resp

    @app.get("/dashboard/")
    async def dashboard_index(request: Request) -> Response:
        if _page_auth(request) == "exchange":
            # The token leaves the address bar (and the history): the cookie carries on.
            return _with_cookie(RedirectResponse("/dashboard/", status_code=303))
        # The page's script calls the API with the token in a header; its files and the
        # WebSocket go by the cookie, so the token is in no URL. It is the service's own
        # token (already checked), URL-quoted, so nothing from the request is echoed.
        html = (DASHBOARD_DIR / "index.html").read_text()
        html = html.replace("?token=__TOKEN__", "").replace("__TOKEN__", quote(token, safe=""))
        resp = HTMLResponse(html, headers={"Cache-Control": "no-store", "Referrer-Policy": "no-referrer"})
        return _with_cookie(resp) if _ok(_bearer(request.headers)) else resp

    @app.get("/dashboard/{name}", dependencies=guard)
    async def dashboard_file(name: str) -> Response:
        files = {p.name: p for p in DASHBOARD_DIR.iterdir() if p.is_file()}
        p = files.get(name)  # only files of the folder, never a path from the request
        if p is None:
            raise HTTPException(404, "no such file")
        types = {".js": "text/javascript", ".css": "text/css", ".html": "text/html", ".svg": "image/svg+xml"}
        return Response(p.read_bytes(), media_type=types.get(p.suffix, "application/octet-stream"))

    @app.get("/api/model", dependencies=guard)
    async def api_model() -> dict[str, Any]:
        return svc.model_info()

    @app.get("/api/workers", dependencies=guard)
    async def api_workers() -> dict[str, Any]:
        return {"workers": [{"worker": n, "calibrated": w.model is not None, "frames": w.frames,
                             "frames_lost": w.frames_lost} for n, w in svc.pipeline.workers.items()]}

    def _worker(name: str):
        if name not in svc.pipeline.workers:
            raise HTTPException(404, f"no worker {name!r}; known: {list(svc.pipeline.workers)}")
        return svc.pipeline.workers[name]

    @app.get("/api/workers/{name}", dependencies=guard)
    async def api_worker(name: str) -> Response:
        _worker(name)
        d = svc.pipeline.snapshot(name)
        d["active_alerts"] = svc.alerts.active(name)
        return JSONResponse(d)

    @app.get("/api/alerts", dependencies=guard)
    async def api_alerts() -> dict[str, Any]:
        return jsonable({"recent": [a.to_dict() for a in svc.alerts.recent[-100:]], "active": svc.alerts.active()})

    @app.get("/api/stats", dependencies=guard)
    async def api_stats() -> dict[str, Any]:
        st = svc.pipeline.stats
        return jsonable({"pipeline": {**st.__dict__, "frames_dropped": st.frames_dropped},
                "source": getattr(getattr(svc.source, "stats", None), "__dict__", {}),
                "latency_p50_s": svc.latency.quantile(0.5), "latency_p99_s": svc.latency.quantile(0.99),
                "source_done": svc.source_done, "source_error": svc.source_error})

    # -- live calibration ------------------------------------------------------------------------
    def _session(name: str) -> CalibrationSession:
        s = svc.calibrations.get(name)
        if s is None:
            raise HTTPException(409, f"no calibration started for {name!r}: POST .../calibration/start first")
        return s

    @app.get("/api/workers/{name}/calibration", dependencies=guard)
    async def cal_status(name: str) -> dict[str, Any]:
        _worker(name)
        s = svc.calibrations.get(name)
        return jsonable(s.status()) if s is not None else {"worker": name, "steps": [], "done": False}

    @app.post("/api/workers/{name}/calibration/start", dependencies=guard_post)
    async def cal_start(name: str, request: Request) -> dict[str, Any]:
        _worker(name)
        body = await body_json(request)
        try:
            steps = calibration_steps(svc.suit, body.get("steps") or None)
        except ErgocapError as e:
            raise HTTPException(422, str(e)) from None
        svc.calibrations[name] = CalibrationSession(svc.pipeline, name, steps)
        return svc.calibrations[name].status()

    @app.post("/api/workers/{name}/calibration/capture/{step}", dependencies=guard_post)
    async def cal_capture(name: str, step: str) -> dict[str, Any]:
        s = _session(name)
        try:
            s.start_capture(step)
        except ErgocapError as e:
            raise HTTPException(422, str(e)) from None
        return s.status()

    @app.post("/api/workers/{name}/calibration/stop", dependencies=guard_post)
    async def cal_stop(name: str) -> dict[str, Any]:
        s = _session(name)
        try:
            s.stop_capture()
        except ErgocapError as e:
            raise HTTPException(409, str(e)) from None
        return s.status()

    @app.post("/api/workers/{name}/calibration/finish", dependencies=guard_post)
    async def cal_finish(name: str) -> Response:
        s = _session(name)
        try:
            cal = await asyncio.to_thread(s.compute)  # a second of numpy: keep the packet loop running
        except ErgocapError as e:
            s.error = str(e)
            return JSONResponse(jsonable(s.status()), status_code=422)
        s.error = None
        s.install()
        if svc.recorder is not None:
            svc.recorder.write_calibration({"worker": name, "calibration": cal.to_dict()})
        if settings.record is not None:
            Path(settings.record).mkdir(parents=True, exist_ok=True)
            cal.save(Path(settings.record) / f"calibration_{name}.json")
        return JSONResponse(jsonable(s.status()))

    @app.post("/api/workers/{name}/calibration/cancel", dependencies=guard_post)
    async def cal_cancel(name: str) -> dict[str, Any]:
        s = svc.calibrations.pop(name, None)
        if s is not None and s.current is not None:
            svc.pipeline.worker(name).capture = None
        return {"worker": name, "cancelled": s is not None}

    # -- WebSocket --------------------------------------------------------------------------------
    allowed_hosts = settings.allowed_hosts
    if allowed_hosts is None and _is_loopback(settings.host):
        allowed_hosts = ("localhost", "127.0.0.1", "::1", "[::1]", settings.host)

    def _host_ok(host: str) -> bool:
        if allowed_hosts is None or not host:
            return True
        name = host.rsplit(":", 1)[0] if not host.endswith("]") else host
        return host in allowed_hosts or name in allowed_hosts or name.strip("[]") in allowed_hosts

    def _origin_ok(origin: str | None, host: str) -> bool:
        if origin is None:
            return True  # not a browser page (a browser always sends Origin on a WebSocket)
        if origin in settings.allowed_origins:
            return True
        return origin in (f"http://{host}", f"https://{host}")

    async def _refuse(websocket: WebSocket, status: int, why: str) -> None:
        try:  # an HTTP answer to the handshake where the server supports it (uvicorn does)
            await websocket.send_denial_response(PlainTextResponse(why, status_code=status))
        except Exception:
            await websocket.close(code=1008)  # else a refused handshake (HTTP 403)

    @app.websocket("/ws")
    async def ws(websocket: WebSocket) -> None:
        host = websocket.headers.get("host", "")
        if not _host_ok(host):
            await _refuse(websocket, 403, f"Host {host!r} not accepted")
            return
        if not _origin_ok(websocket.headers.get("origin"), host):
            await _refuse(websocket, 403, "cross-origin WebSocket refused")
            return
        if not (_ok(_bearer(websocket.headers)) or _cookie_ok(websocket.cookies)):
            await _refuse(websocket, 401, "missing or wrong token")
            return
        await websocket.accept()
        await websocket.send_text(json.dumps({"type": "hello", "model": svc.model_info(),
                                              "alerts": [a.to_dict() for a in svc.alerts.recent[-20:]]}))
        svc.clients.add(websocket)
        try:
            while True:
                msg = await websocket.receive_text()
                if len(msg) > settings.max_request_bytes:
                    await websocket.close(code=1009)  # message too big
                    break
        except WebSocketDisconnect:
            pass
        finally:
            svc.clients.discard(websocket)

    return app


#: The dashboard's session cookie.
COOKIE = "ergocap_session"


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class _BodyLimit:
    """ASGI middleware: a request whose ``Content-Length`` is above ``limit`` gets 413 before
    any of its body is read (bodies without one are limited where they are read)."""

    def __init__(self, app: Any, limit: int) -> None:
        self.app = app
        self.limit = limit

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] == "http":
            for k, v in scope.get("headers", ()):
                if k == b"content-length":
                    try:
                        n = int(v)
                    except ValueError:
                        n = -1
                    if n < 0 or n > self.limit:
                        resp = PlainTextResponse(f"request body above {self.limit} bytes" if n > 0 else
                                                 "bad Content-Length", status_code=413 if n > 0 else 400,
                                                 headers={"Connection": "close"})
                        await resp(scope, receive, send)
                        return
        await self.app(scope, receive, send)
