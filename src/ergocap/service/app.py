"""The HTTP face of the live service: endpoints, authentication, the dashboard, the WebSocket.

``ergocap serve`` builds :class:`~ergocap.service.settings.ServiceSettings` and calls
:func:`create_app`; tests build the settings (and may inject a source object)
themselves. Routes only read and steer :class:`~ergocap.service.live_service.LiveService`.

Endpoints (all but ``GET /health`` need ``Authorization: Bearer <token>`` or, for the
browser page, ``?token=<token>``; 401 otherwise):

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

    def _ok(given: str | None) -> bool:
        return bool(given) and secrets.compare_digest(given.encode(), token.encode())

    async def auth(request: Request) -> None:
        h = request.headers.get("authorization", "")
        given = h[7:].strip() if h[:7].lower() == "bearer " else request.query_params.get("token")
        if not _ok(given):
            raise HTTPException(401, "missing or wrong token", headers={"WWW-Authenticate": "Bearer"})

    async def body_json(request: Request) -> dict[str, Any]:
        raw = await request.body()
        if len(raw) > settings.max_request_bytes:
            raise HTTPException(413, f"request body above {settings.max_request_bytes} bytes")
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

    @app.get("/health")
    async def health() -> dict[str, Any]:
        return {"status": "ok", "workers": len(svc.pipeline.workers), "source_done": svc.source_done,
                "source_error": svc.source_error}

    @app.get("/metrics", dependencies=guard)
    async def metrics() -> Response:
        return PlainTextResponse(svc.metrics_text(), media_type="text/plain; version=0.0.4")

    @app.get("/", dependencies=guard)
    async def root() -> Response:
        return RedirectResponse(f"/dashboard/?token={quote(token)}")

    @app.get("/dashboard/", dependencies=guard)
    async def dashboard_index() -> Response:
        # The page's own requests carry the token as a query parameter; it is the service's
        # token (already checked), URL-quoted, so nothing from the request is echoed.
        html = (DASHBOARD_DIR / "index.html").read_text().replace("__TOKEN__", quote(token, safe=""))
        return HTMLResponse(html, headers={"Cache-Control": "no-store"})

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

    @app.post("/api/workers/{name}/calibration/start", dependencies=guard)
    async def cal_start(name: str, request: Request) -> dict[str, Any]:
        _worker(name)
        body = await body_json(request)
        try:
            steps = calibration_steps(svc.suit, body.get("steps") or None)
        except ErgocapError as e:
            raise HTTPException(422, str(e)) from None
        svc.calibrations[name] = CalibrationSession(svc.pipeline, name, steps)
        return svc.calibrations[name].status()

    @app.post("/api/workers/{name}/calibration/capture/{step}", dependencies=guard)
    async def cal_capture(name: str, step: str) -> dict[str, Any]:
        s = _session(name)
        try:
            s.start_capture(step)
        except ErgocapError as e:
            raise HTTPException(422, str(e)) from None
        return s.status()

    @app.post("/api/workers/{name}/calibration/stop", dependencies=guard)
    async def cal_stop(name: str) -> dict[str, Any]:
        s = _session(name)
        try:
            s.stop_capture()
        except ErgocapError as e:
            raise HTTPException(409, str(e)) from None
        return s.status()

    @app.post("/api/workers/{name}/calibration/finish", dependencies=guard)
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

    @app.post("/api/workers/{name}/calibration/cancel", dependencies=guard)
    async def cal_cancel(name: str) -> dict[str, Any]:
        s = svc.calibrations.pop(name, None)
        if s is not None and s.current is not None:
            svc.pipeline.worker(name).capture = None
        return {"worker": name, "cancelled": s is not None}

    # -- WebSocket --------------------------------------------------------------------------------
    @app.websocket("/ws")
    async def ws(websocket: WebSocket) -> None:
        h = websocket.headers.get("authorization", "")
        given = h[7:].strip() if h[:7].lower() == "bearer " else websocket.query_params.get("token")
        if not _ok(given):
            try:  # an HTTP 401 answer to the handshake where the server supports it (uvicorn does)
                await websocket.send_denial_response(PlainTextResponse("missing or wrong token", status_code=401))
            except Exception:
                await websocket.close(code=1008)  # else a refused handshake (HTTP 403)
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
