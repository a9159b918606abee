"""The live service: a source, the pipeline, warnings, recording, and the dashboard over HTTP.

``ergocap serve`` builds :class:`ServiceSettings` and calls :func:`create_app`; tests
build the settings (and may inject a source object) themselves. The service is a thin
shell: every figure comes from :class:`~ergocap.live.pipeline.LivePipeline` and
:class:`~ergocap.live.alerts.AlertEngine`.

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
import bisect
import contextlib
import json
import logging
import math
import os
import secrets
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable
from urllib.parse import quote

from fastapi import Depends, FastAPI, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import HTMLResponse, JSONResponse, PlainTextResponse, RedirectResponse, Response

from ..io.recording import InputError
from .alerts import DEFAULT_RULES, Alert, AlertEngine, CallbackSink, Rule, load_rules
from .pipeline import CalibrationSession, FrameResult, LivePipeline, PipelineConfig, _num, json_safe
from .types import Source

__all__ = ["ServiceSettings", "LiveService", "create_app", "LatencyHistogram", "DASHBOARD_DIR"]

log = logging.getLogger(__name__)

DASHBOARD_DIR = Path(__file__).with_name("dashboard")


@dataclass
class ServiceSettings:
    """Everything the service is configured with (the CLI builds it; tests replace it).

    Attributes
    ----------
    suit : Path
    source : str
        ``replay:PATH[@SPEED]``, ``mvn-udp:PORT``, ``motion-sdk:HOST:PORT``, ``lsl:NAME``, ``sim:N``.
    calibration : Path, optional
        Body calibration JSON; without one, workers are calibrated live from the dashboard
        (segment-level streams such as MVN need none).
    record : Path, optional
        Folder of the append-only recording.
    host, port : str, int
        Loopback unless told otherwise.
    token : str, optional
        Bearer token; ``ERGOCAP_TOKEN`` when None; a random one is made (and logged) if neither.
    rules : Path, optional
        Warning rules (TOML/JSON); default :data:`~ergocap.live.alerts.DEFAULT_RULES`.
    pipeline_config : Path, optional
        Zones and pipeline settings (TOML/JSON).
    mqtt : str, optional
        ``HOST:PORT`` of an MQTT broker for the warnings.
    mqtt_prefix : str
    lsl_markers : str, optional
        Name of an LSL marker stream for the warnings.
    ft : str, optional
        F/T sensor stream (``udp:[HOST:]PORT`` or ``lsl:NAME``) for the loads stage; the
        same as ``ft`` in the config's ``[loads]`` table, which it overrides.
    height_m : float, optional
    display_hz : float
        Rate of the frames pushed to dashboards.
    gather_ms : float
        Burst sources (MVN UDP): queued frames wait at most this long for the other
        active workers' frames of the same tick, so that one kernel pass serves them all
        (0: process every burst at once). See :meth:`LivePipeline.ready_to_flush`.
    max_request_bytes : int
        Largest accepted HTTP request body / WebSocket message from a client.
    """

    suit: Path
    source: str
    calibration: Path | None = None
    record: Path | None = None
    host: str = "127.0.0.1"
    port: int = 8000
    token: str | None = None
    rules: Path | None = None
    pipeline_config: Path | None = None
    mqtt: str | None = None
    mqtt_prefix: str = "ergocap"
    lsl_markers: str | None = None
    ft: str | None = None
    height_m: float | None = None
    display_hz: float = 20.0
    gather_ms: float = 1.0
    max_request_bytes: int = 64 * 1024
    extra: dict[str, Any] = field(default_factory=dict)

    def resolved_token(self) -> str:
        """The token in force (argument, then ``ERGOCAP_TOKEN``, then a random one, kept)."""
        if not self.token:
            self.token = os.environ.get("ERGOCAP_TOKEN") or secrets.token_urlsafe(18)
        return self.token


class LatencyHistogram:
    """A Prometheus histogram of frame latencies (seconds), plus exact recent quantiles.

    Parameters
    ----------
    buckets : sequence of float
        Upper bounds (s).
    keep : int
        Recent samples kept for :meth:`quantile` (the benchmark's p50/p99).
    """

    def __init__(self, buckets=(0.0002, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.5, 1.0),
                 keep: int = 100_000) -> None:
        self.buckets = tuple(buckets)
        self.counts = [0] * (len(self.buckets) + 1)
        self.sum = 0.0
        self.n = 0
        self.keep = keep
        self.recent: list[float] = []

    def observe(self, x: float) -> None:
        """Add one latency."""
        self.counts[bisect.bisect_left(self.buckets, x)] += 1
        self.sum += x
        self.n += 1
        if len(self.recent) >= self.keep:
            del self.recent[: self.keep // 2]
        self.recent.append(x)

    def quantile(self, p: float) -> float:
        """Quantile ``p`` in [0, 1] of the recent samples (NaN when empty)."""
        if not self.recent:
            return float("nan")
        s = sorted(self.recent)
        return s[min(len(s) - 1, int(round(p * (len(s) - 1))))]

    def prometheus(self, name: str, help_: str) -> list[str]:
        """Text exposition lines."""
        out = [f"# HELP {name} {help_}", f"# TYPE {name} histogram"]
        acc = 0
        for b, c in zip(self.buckets, self.counts):
            acc += c
            out.append(f'{name}_bucket{{le="{b:g}"}} {acc}')
        out.append(f'{name}_bucket{{le="+Inf"}} {self.n}')
        out.append(f"{name}_sum {self.sum:.9f}")
        out.append(f"{name}_count {self.n}")
        return out


def open_source(spec: str, suit_format: str | None = None) -> Source:
    """A source from its ``--source`` string (the sources package's parser).

    Raises
    ------
    InputError
        If the string names no known source.
    """
    from .sources import SourceSpecError, parse_source

    try:
        return parse_source(spec, suit_format)
    except SourceSpecError as e:
        raise InputError(str(e)) from None


class LiveService:
    """The running service: owns the pipeline, the alert engine, sinks, recorder and clients.

    Parameters
    ----------
    settings : ServiceSettings
    source : Source, optional
        Injected source (tests); default from ``settings.source``.
    """

    def __init__(self, settings: ServiceSettings, source: Source | None = None) -> None:
        from ..body.model import build_body_model
        from ..calibration import BodyCalibration
        from ..io.suit import load_suit

        self.settings = settings
        self.token = settings.resolved_token()
        self.suit = load_suit(settings.suit)
        cal = BodyCalibration.load(settings.calibration) if settings.calibration else None
        subj = self.suit.subject
        cb = cal.body if cal is not None else {}
        h = settings.height_m or cb.get("height_m") or subj.get("height_m") or 1.75
        lengths = dict(subj.get("lengths_m", {}))
        lengths.update(cb.get("lengths_m", {}) or {})
        try:
            self.body = build_body_model(list(self.suit.segments), float(h),
                                         cb.get("model") or subj.get("model", "drillis_contini"), lengths)
        except ValueError as e:
            raise InputError(f"suit {settings.suit}: {e}") from None
        config = PipelineConfig.load(settings.pipeline_config) if settings.pipeline_config else PipelineConfig()
        self.source = source if source is not None else open_source(settings.source, self.suit.format)
        if config.rate_hz is None and getattr(self.source, "rate_hz", None):
            config.rate_hz = float(self.source.rate_hz)
        rec = getattr(self.source, "recording", None)
        if config.rate_hz is None and rec is not None:
            config.rate_hz = float(rec.rate_hz)
        if settings.ft:
            config.loads = dict(config.loads or {}, ft=settings.ft)
        self.loads_stage, self.ocra_stage, self.ft_source = None, None, None
        stages: list[Any] = []
        if config.loads is not None:
            from .sources.ft import parse_ft_source
            from .stages import LoadsSettings, LoadsStage

            ls = LoadsSettings.from_dict(config.loads, where=f"{settings.pipeline_config}: [loads]")
            try:
                self.loads_stage = LoadsStage(self.body, ls)
            except ValueError as e:
                raise InputError(f"{settings.pipeline_config}: [loads]: {e}") from None
            stages.append(self.loads_stage)
            if ls.ft:
                try:
                    self.ft_source = parse_ft_source(ls.ft)
                except (ValueError, OSError) as e:
                    raise InputError(f"{settings.pipeline_config}: [loads] ft: {e}") from None
        stages += _score_stages()
        try:
            from .stages import OcraStage

            oc = dict(config.ocra)
            self.ocra_stage = OcraStage(chunk_frames=int(oc.pop("chunk_frames", 100)), tables_version=oc.pop("tables_version", None),
                                        interpolation=str(oc.pop("interpolation", "linear")), loads=self.loads_stage)
            if oc:
                raise InputError(f"{settings.pipeline_config}: [ocra]: unknown keys {sorted(oc)}; expected chunk_frames, "
                                 "tables_version, interpolation")
            stages.append(self.ocra_stage)
        except ImportError:  # no ergonomics package in this build: no OCRA stage
            pass
        self.pipeline = LivePipeline(self.suit, self.body, cal, config, sensor_segments=self._sensor_map(rec),
                                     score_stages=stages)
        self.ft_unassigned = 0
        # Running OCRA updates after the tick's scores and warnings, not before them.
        self.pipeline.defer_background = True
        self._background_scheduled = False
        rules: list[Rule] = load_rules(settings.rules) if settings.rules else list(DEFAULT_RULES)
        self.sinks: list[Any] = []
        self.clients: set[Any] = set()
        self._alert_queue: list[dict[str, Any]] = []
        self.alerts = AlertEngine(rules, [CallbackSink(self._on_alert)])
        self.recorder = None
        if settings.record is not None:
            from .recorder import Recorder

            self.recorder = Recorder(settings.record, meta={"suit": str(settings.suit), "source": settings.source,
                                                             "rate_hz": config.rate_hz, "ecs": self.suit.ecs})
            self.alerts.sinks.append(CallbackSink(lambda a: self.recorder.write_warning(a.to_dict())))
        if settings.mqtt:
            from .alerts import MqttSink

            host, _, port = settings.mqtt.rpartition(":")
            self.sinks.append(MqttSink(host or "127.0.0.1", int(port or 1883), settings.mqtt_prefix))
        if settings.lsl_markers:
            from .alerts import LslMarkerSink

            self.sinks.append(LslMarkerSink(settings.lsl_markers))
        self.alerts.sinks.extend(self.sinks)
        self.latency = LatencyHistogram()
        self.calibrations: dict[str, CalibrationSession] = {}
        self.started = time.monotonic()
        self.source_done = False
        self.source_error: str | None = None
        self._flush_scheduled = False
        self._gather_timer: asyncio.TimerHandle | None = None
        self._tasks: list[asyncio.Task] = []
        self.on_frames: list[Callable[[list[FrameResult]], None]] = []
        self.cobot_view: Callable[[], dict[str, Any]] | None = None

    def _sensor_map(self, rec: Any) -> dict[str, str] | None:
        """Sensor id → segment for a replayed per-sensor take (the suit matches file names)."""
        if rec is None:
            return None
        try:
            cols = self.suit.match(rec)
        except InputError:
            return None
        return {rec.sensor_ids[c]: s for s, c in cols.items()}

    # -- the packet loop -----------------------------------------------------------------
    async def run_source(self) -> None:
        """Feed every packet of the source to the pipeline; never stops on bad data."""
        loop = asyncio.get_running_loop()
        rec = self.recorder
        try:
            if hasattr(self.source, "batches"):
                await self._run_batches()
                return
            async for pkt in self.source.packets():
                try:
                    if rec is not None:
                        rec.write_packet(pkt)  # everything received, before any judgement of it
                    self.pipeline.ingest(pkt)
                except Exception:  # one bad packet is counted and dropped; the stream goes on
                    self.pipeline.stats.dropped_malformed += 1
                    log.debug("packet dropped", exc_info=True)
                if not self._flush_scheduled:
                    # Every packet that arrives before the loop comes round again joins this
                    # batch: one kernel call per tick for all workers.
                    self._flush_scheduled = True
                    loop.call_soon(self.flush)
        except asyncio.CancelledError:
            raise
        except Exception as e:  # a source that dies is reported, the service stays up
            self.source_error = f"{type(e).__name__}: {e}"
            log.exception("source failed")
        finally:
            self.pipeline.drain()
            self.flush()
            self.pipeline.finish_stages()
            self.source_done = True

    async def run_ft(self) -> None:
        """Feed the F/T stream to the loads stage (and the recording); never stops on bad data."""
        src, stage, rec = self.ft_source, self.loads_stage, self.recorder
        if src is None or stage is None:
            return
        try:
            async for fp in src.packets():
                if rec is not None:
                    rec.write_event("ft", {"sensor": fp.sensor, "arrival_time_s": fp.arrival_time_s,
                                           "sample_time_s": fp.sample_time_s, "counter": fp.counter,
                                           "force_N": [float(x) for x in fp.force_N],
                                           "torque_Nm": [float(x) for x in fp.torque_Nm]})
                worker = stage.settings.worker or next(iter(self.pipeline.workers), None)
                if worker is None:
                    self.ft_unassigned += 1  # no worker yet to give it to
                    continue
                stage.push_wrench(worker, fp.force_N, fp.torque_Nm, fp.arrival_time_s)
        except asyncio.CancelledError:
            raise
        except Exception:  # an F/T stream that dies is logged; kinematics and scores go on
            log.exception("F/T source failed")

    async def _run_batches(self) -> None:
        """Bursts from a source that hands them over whole: ingest each in one pass, then
        process it at once (no extra trip round the event loop between arrival and scores)."""
        rec = self.recorder
        pl = self.pipeline
        loop = asyncio.get_running_loop()
        gather = max(0.0, float(self.settings.gather_ms)) / 1000.0
        async for pkts, quat in self.source.batches():
            if rec is not None:
                for pkt in pkts:
                    rec.write_packet(pkt)  # everything received, before any judgement of it
            try:
                pl.ingest_many(pkts, quat)
            except Exception:  # not expected (ingest counts bad data itself); counted, the stream goes on
                pl.stats.dropped_malformed += 1
                log.debug("burst ingest failed", exc_info=True)
            self._flush_when_ready(loop, gather)

    def _flush_when_ready(self, loop: asyncio.AbstractEventLoop, gather_s: float) -> None:
        """Flush now if the tick is complete (or waited long enough), else by a deadline."""
        pl = self.pipeline
        now = time.monotonic()
        if pl.ready_to_flush(now, gather_s):
            if self._gather_timer is not None:
                self._gather_timer.cancel()
                self._gather_timer = None
            self.flush()
        elif self._gather_timer is None and pl.pending:
            wait = gather_s - (now - (pl.oldest_pending_arrival_s or now))
            self._gather_timer = loop.call_later(max(wait, 0.0), self._gather_deadline)

    def _gather_deadline(self) -> None:
        self._gather_timer = None
        self.flush()

    def flush(self) -> list[FrameResult]:
        """Process the queued frames; warnings; latency."""
        self._flush_scheduled = False
        frames = self.pipeline.flush()
        if not frames:
            return frames
        by_worker: dict[str, list[FrameResult]] = {}
        for f in frames:
            by_worker.setdefault(f.worker, []).append(f)
        for name, fs in by_worker.items():
            self.alerts.evaluate(self.pipeline.workers[name], fs)
        now = time.monotonic()
        obs = self.latency.observe
        for f in frames:
            obs(now - f.arrival_time_s)
        for cb in self.on_frames:
            cb(frames)
        if not self._background_scheduled:
            self._background_scheduled = True
            try:
                asyncio.get_running_loop().call_soon(self._run_background)
            except RuntimeError:  # no loop (a direct call): run it now
                self._run_background()
        return frames

    def _run_background(self) -> None:
        self._background_scheduled = False
        self.pipeline.run_background()

    def _on_alert(self, a: Alert) -> None:
        self._alert_queue.append({"type": "alert", "alert": a.to_dict()})

    # -- dashboard push ------------------------------------------------------------------------
    def model_info(self) -> dict[str, Any]:
        """Static description for the dashboard."""
        p = self.pipeline
        return {
            "suit": self.suit.name,
            "segments": list(p.segments),
            "angle_names": list(p.angle_names),
            "point_names": list(p.point_names),
            "bones": [list(b) for b in p.bones],
            "zones": [{"angle": z.angle, "bounds_deg": list(z.bounds_deg), "absolute": z.absolute, "labels": z.labels()}
                      for z in p.config.zones if z.angle in p.angle_names],
            "rules": [{"id": r.id, "kind": r.kind, "target": r.target, "threshold": r.threshold, "for_s": r.for_s,
                       "severity": r.severity, "message": r.describe()} for r in self.alerts.rules],
            "display_hz": self.settings.display_hz,
        }

    def display_frame(self) -> dict[str, Any]:
        """Compact state of every worker for one dashboard update."""
        out = {}
        for name, w in self.pipeline.workers.items():
            f = w.last
            d: dict[str, Any] = {"calibrated": w.model is not None, "frames": w.frames,
                                 "lost": w.frames_lost, "late": w.frames_late}
            if f is not None:
                d["t"] = f.sample_time_s
                d["valid"] = [bool(x) for x in f.valid]
                if f.angles_rad is not None:
                    d["angles_deg"] = [_num(math.degrees(a)) if a == a else None for a in f.angles_rad]
                    d["positions"] = [[_num(x) for x in p] for p in f.positions_m]
                d["scores"] = {k: _num(v) for k, v in {**w.scores_running, **f.scores}.items()}
            exp = w.exposure()
            if exp is not None:
                d["exposure"] = exp.to_dict()
            d["active_alerts"] = [a["rule"] for a in self.alerts.active(name)]
            d["coverage"] = w.frames / (w.frames + w.frames_lost) if w.frames + w.frames_lost else None
            out[name] = d
        msg = {"type": "frame", "time": time.time(), "workers": out, "source_done": self.source_done}
        if self.cobot_view is not None:  # ergocap.robot.dashboard.cobot_view of a running controller
            msg["cobot"] = self.cobot_view()
        return json_safe(msg)

    async def broadcast_loop(self) -> None:
        """Push warnings at once and worker frames at the display rate to every dashboard."""
        period = 1.0 / max(self.settings.display_hz, 0.5)
        next_frame = 0.0
        while True:
            await asyncio.sleep(min(period, 0.05))
            msgs = []
            if self._alert_queue:
                msgs, self._alert_queue = self._alert_queue, []
            now = time.monotonic()
            if self.clients and now >= next_frame:
                next_frame = now + period
                msgs.append(self.display_frame())
            if not self.clients or not msgs:
                continue
            texts = [json.dumps(m) for m in msgs]
            for ws in list(self.clients):
                try:
                    for t in texts:
                        await ws.send_text(t)
                except Exception:
                    self.clients.discard(ws)

    async def start(self) -> None:
        """Start the source and broadcast tasks."""
        self._tasks = [asyncio.create_task(self.run_source(), name="ergocap-source"),
                       asyncio.create_task(self.broadcast_loop(), name="ergocap-broadcast")]
        if self.ft_source is not None:
            self._tasks.append(asyncio.create_task(self.run_ft(), name="ergocap-ft"))

    async def stop(self) -> None:
        """Stop the source, flush the recorder, close the sinks."""
        if self._gather_timer is not None:
            self._gather_timer.cancel()
            self._gather_timer = None
        with contextlib.suppress(Exception):
            await self.source.close()
        if self.ft_source is not None:
            with contextlib.suppress(Exception):
                await self.ft_source.close()
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t
        for s in self.sinks:
            with contextlib.suppress(Exception):
                s.close()
        if self.recorder is not None:
            self.recorder.close()

    # -- metrics ------------------------------------------------------------------------------------
    def metrics_text(self) -> str:
        """Prometheus text exposition."""
        st = self.pipeline.stats
        ss = getattr(self.source, "stats", None)
        lines: list[str] = []

        def counter(name: str, help_: str, value: float | dict[str, float], label: str = "reason") -> None:
            lines.append(f"# HELP {name} {help_}")
            lines.append(f"# TYPE {name} counter")
            if isinstance(value, dict):
                for k, v in value.items():
                    lines.append(f'{name}{{{label}="{k}"}} {v}')
            else:
                lines.append(f"{name} {value}")

        src_drop = {"oversize": 0, "malformed": 0, "unknown_sensor": 0}
        if ss is not None:
            src_drop = {"oversize": ss.dropped_oversize, "malformed": ss.dropped_malformed,
                        "unknown_sensor": ss.dropped_unknown_sensor}
        counter("ergocap_frames_total", "Frames processed (kinematics, exposure, scores).", st.frames)
        counter("ergocap_frames_dropped_total",
                "Frames received but not processed: duplicates, too late, malformed (pipeline and source).",
                st.frames_dropped + src_drop["oversize"] + src_drop["malformed"])
        counter("ergocap_packets_dropped_total", "Packets or sensor samples dropped, by reason.", {
            "duplicate": st.dropped_duplicate, "late": st.dropped_late, "malformed": st.dropped_malformed,
            "unknown_sensor": st.dropped_unknown_sensor, "source_oversize": src_drop["oversize"],
            "source_malformed": src_drop["malformed"], "source_unknown_sensor": src_drop["unknown_sensor"]})
        counter("ergocap_packets_total", "Packets handed to the pipeline.", st.packets)
        counter("ergocap_source_received_total", "Messages the source received.", ss.received if ss is not None else 0)
        counter("ergocap_frames_lost_total", "Frames never received (counter gaps), as of now.", st.frames_lost)
        counter("ergocap_frames_late_total", "Frames received out of order and still processed.", st.frames_late)
        counter("ergocap_quaternions_invalid_total", "Sensor samples flagged as gaps, by reason.",
                {"nan": st.quat_nan, "non_unit": st.quat_nonunit})
        counter("ergocap_alerts_total", "Warnings raised and cleared.", dict(self.alerts.counts), label="state")
        if self.ft_source is not None:
            fs = self.ft_source.stats
            counter("ergocap_ft_samples_total", "F/T samples received.", fs.received)
            counter("ergocap_ft_dropped_total", "F/T datagrams dropped, by reason.",
                    {"oversize": fs.dropped_oversize, "malformed": fs.dropped_malformed, "unassigned": self.ft_unassigned})
        lines += ["# HELP ergocap_workers Workers seen.", "# TYPE ergocap_workers gauge",
                  f"ergocap_workers {len(self.pipeline.workers)}"]
        lines += self.latency.prometheus("ergocap_frame_latency_seconds", "Packet arrival to scores computed.")
        return "\n".join(lines) + "\n"


def _score_stages() -> list:
    """Per-frame ergonomic score stages, when the ergonomics package provides them."""
    from .pipeline import default_score_stages

    return default_score_stages()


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
        return json_safe({"recent": [a.to_dict() for a in svc.alerts.recent[-100:]], "active": svc.alerts.active()})

    @app.get("/api/stats", dependencies=guard)
    async def api_stats() -> dict[str, Any]:
        st = svc.pipeline.stats
        return json_safe({"pipeline": {**st.__dict__, "frames_dropped": st.frames_dropped},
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
        return json_safe(s.status()) if s is not None else {"worker": name, "steps": [], "done": False}

    @app.post("/api/workers/{name}/calibration/start", dependencies=guard)
    async def cal_start(name: str, request: Request) -> dict[str, Any]:
        _worker(name)
        body = await body_json(request)
        from .pipeline import default_calibration_steps

        steps = default_calibration_steps(svc.suit)
        want = body.get("steps")
        if want:
            by = {s.name: s for s in steps}
            from .pipeline import _INSTRUCTIONS, CalibrationStep
            from ..calibration import MOVEMENTS, POSES

            steps = []
            for n in want:
                if n in by:
                    steps.append(by[n])
                elif n in POSES:
                    steps.append(CalibrationStep(n, "static", 3.0, _INSTRUCTIONS[n]))
                elif n in MOVEMENTS:
                    steps.append(CalibrationStep(n, "functional", 10.0, _INSTRUCTIONS.get(n, n)))
                else:
                    raise HTTPException(422, f"unknown calibration step {n!r}")
        svc.calibrations[name] = CalibrationSession(svc.pipeline, name, steps)
        return svc.calibrations[name].status()

    @app.post("/api/workers/{name}/calibration/capture/{step}", dependencies=guard)
    async def cal_capture(name: str, step: str) -> dict[str, Any]:
        s = _session(name)
        try:
            s.start_capture(step)
        except InputError as e:
            raise HTTPException(422, str(e)) from None
        return s.status()

    @app.post("/api/workers/{name}/calibration/stop", dependencies=guard)
    async def cal_stop(name: str) -> dict[str, Any]:
        s = _session(name)
        try:
            s.stop_capture()
        except InputError as e:
            raise HTTPException(409, str(e)) from None
        return s.status()

    @app.post("/api/workers/{name}/calibration/finish", dependencies=guard)
    async def cal_finish(name: str) -> Response:
        s = _session(name)
        try:
            cal = await asyncio.to_thread(s.compute)  # a second of numpy: keep the packet loop running
        except InputError as e:
            s.error = str(e)
            return JSONResponse(json_safe(s.status()), status_code=422)
        s.error = None
        s.install()
        if svc.recorder is not None:
            svc.recorder.write_calibration({"worker": name, "calibration": cal.to_dict()})
        if settings.record is not None:
            Path(settings.record).mkdir(parents=True, exist_ok=True)
            cal.save(Path(settings.record) / f"calibration_{name}.json")
        return JSONResponse(json_safe(s.status()))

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
