"""The running live service: a source, the live engine, warnings, recording, dashboard push.

``ergocap serve`` builds :class:`~ergocap.service.settings.ServiceSettings` and calls
:func:`~ergocap.service.app.create_app`; ``kinematics --live`` and ``assess --live`` run the
same :class:`LiveService` over a replay without HTTP (:mod:`ergocap.service.offline`).
The service is a thin shell: its engine is :meth:`ergocap.pipeline.Pipeline.live` (the
batch stages, frame by frame) and every figure comes from it and from
:class:`~ergocap.live.alerts.AlertEngine`.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import json
import logging
import math
import time
from typing import Any, Callable

import numpy as np

from ..errors import ConfigError, InputError
from ..io.jsonable import finite_or_none, jsonable
from ..kinematics.conditioning import DEFAULT_MARGIN_DEG, near_gimbal_lock
from ..live.alerts import DEFAULT_RULES, Alert, AlertEngine, CallbackSink, Rule, load_rules
from ..live.calibration import CalibrationSession
from ..live.frames import FrameResult
from ..live.labels import label, labels_for
from ..live.loads_stage import LoadsSettings
from ..live.types import Source
from ..pipeline import Pipeline
from .metrics import LatencyHistogram, metrics_text
from .settings import ServiceSettings

__all__ = ["LiveService", "open_source"]

log = logging.getLogger(__name__)


def open_source(spec: str, suit_format: str | None = None) -> Source:
    """A source from its ``--source`` string (the sources package's parser).

    Raises
    ------
    InputError
        If the string names no known source.
    """
    from ..live.sources import SourceSpecError, parse_source

    try:
        return parse_source(spec, suit_format)
    except SourceSpecError as e:
        raise InputError(str(e)) from None


def _finite_list(a: np.ndarray) -> list[Any]:
    """``a.tolist()`` with None where a value is not finite (JSON has no NaN); nested for 2-D."""
    if np.isfinite(a).all():
        return a.tolist()
    if a.ndim > 1:
        return [_finite_list(r) for r in a]
    return [x if math.isfinite(x) else None for x in a.tolist()]


class LiveService:
    """The running service: owns the pipeline, the alert engine, sinks, recorder and clients.

    Parameters
    ----------
    settings : ServiceSettings
    source : Source, optional
        Injected source (tests, offline replays); default from ``settings.source``.
    pipeline : Pipeline, optional
        The pipeline to run (default built from the settings' suit, calibration, stature
        and live config).
    """

    def __init__(self, settings: ServiceSettings, source: Source | None = None, pipeline: Pipeline | None = None) -> None:
        self.settings = settings
        self.token = settings.resolved_token()
        #: The pipeline the service runs live: built from the settings' files unless given.
        self.spec = pipeline if pipeline is not None else Pipeline.from_files(
            settings.suit, settings.calibration, height_m=settings.height_m, live_config=settings.pipeline_config,
            task=settings.task)
        self.suit = self.spec.suit
        self.body = self.spec.body
        config = self.spec.live_config
        if source is None:  # serve: the kernel loaded before the socket is bound, not while datagrams queue
            self.prepare()
        self.source = source if source is not None else open_source(settings.source, self.suit.format)
        if config.rate_hz is None and getattr(self.source, "rate_hz", None):
            config.rate_hz = float(self.source.rate_hz)
        rec = getattr(self.source, "recording", None)
        if config.rate_hz is None and rec is not None:
            config.rate_hz = float(rec.rate_hz)
        where = str(settings.pipeline_config or "live config")
        loads = None
        if settings.ft or config.loads is not None:
            loads = LoadsSettings.from_dict(dict(config.loads or {}, **({"ft": settings.ft} if settings.ft else {})),
                                            where=f"{where}: [loads]")
        self.ft_source = None
        if loads is not None and loads.ft:
            from ..live.sources.ft import parse_ft_source

            try:
                self.ft_source = parse_ft_source(loads.ft)
            except (ValueError, OSError) as e:
                raise ConfigError(f"{where}: [loads] ft: {e}") from None
        live = dict(sensor_segments=self.spec.sensor_map(rec) if rec is not None else None, loads=loads,
                    collect=settings.collect)
        if settings.extra.get("engine", "local") == "ray":  # serve --engine ray: the workers' pipelines as Ray actors
            from .ray_engine import ray_pipeline

            self.pipeline = ray_pipeline(self.spec, settings.extra, **live)
        else:
            self.pipeline = self.spec.live(**live)
        self.loads_stage = self.pipeline.loads_stage
        self.ocra_stage = self.pipeline.ocra_stage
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
            from ..live.recorder import Recorder

            self.recorder = Recorder(settings.record, meta={"suit": str(settings.suit), "source": settings.source,
                                                             "rate_hz": config.rate_hz, "ecs": self.suit.ecs},
                                     archive=settings.extra.get("record_archive"))  # serve --record-format parquet
            self.alerts.sinks.append(CallbackSink(lambda a: self.recorder.write_warning(a.to_dict())))
        if settings.mqtt:
            from ..live.alerts import MqttSink

            host, _, port = settings.mqtt.rpartition(":")
            self.sinks.append(MqttSink(host or "127.0.0.1", int(port or 1883), settings.mqtt_prefix))
        if settings.lsl_markers:
            from ..live.alerts import LslMarkerSink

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
        self._ocra_sent: dict[str, int] = {}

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
        """Static description for the dashboard: the skeleton, the zones, the rules, and every
        figure's label in words (:mod:`ergocap.live.labels`)."""
        p = self.pipeline
        return {
            "suit": self.suit.name,
            "segments": list(p.segments),
            "angle_names": list(p.angle_names),
            "point_names": list(p.point_names),
            "bones": [list(b) for b in p.bones],
            "zones": [{"angle": z.angle, "label": label(z.angle), "bounds_deg": list(z.bounds_deg), "absolute": z.absolute,
                       "labels": z.labels(), "names": z.names(), "levels": z.zone_levels(), "source": z.source}
                      for z in p.config.zones if z.angle in p.angle_names],
            "rules": [{"id": r.id, "kind": r.kind, "target": r.target, "label": label(r.target), "threshold": r.threshold,
                       "for_s": r.for_s, "severity": r.severity, "message": r.describe()} for r in self.alerts.rules],
            "labels": labels_for([*p.angle_names, *self._score_keys()]),
            "task": str(self.spec.task.source) if self.spec.task is not None else None,
            "display_hz": self.settings.display_hz,
            "gimbal_lock": self._gimbal_lock_model(),
        }

    def _gimbal_lock_model(self) -> dict[str, Any]:
        """Which angles the dashboard flags near a decomposition's lock, as the scorers read them
        (:class:`ergocap.kinematics.conditioning.ScoringAngles`): each joint's middle angle, the
        first angle the scorers replace by the elevation there, and the joint's ill-conditioned pair."""
        names = list(self.pipeline.angle_names)
        locks = near_gimbal_lock(names, np.zeros((1, len(names))))
        return {"margin_deg": DEFAULT_MARGIN_DEG,
                "joints": [{"joint": g.joint, "middle": g.middle, "outer": list(g.outer),
                            "elevation": g.elevation} for g in locks]}

    def _score_keys(self) -> list[str]:
        """Every score key the stages can write for this suit's arms (for their labels)."""
        sides = [s for s in ("right", "left") if any(n.startswith(s + "_") for n in self.pipeline.angle_names)]
        keys = ["cycle_period_s", "region:trunk", "region:neck"]
        for m in ("rula", "reba"):
            keys += [m, f"{m}_max", f"{m}_mean", f"{m}_high_share", f"{m}_uncovered_s", *(f"{m}:{s}" for s in sides)]
        for s in sides:
            keys += [f"{k}:{s}" for k in ("ocra_index", "ocra_band", "ocra_pom", "ocra_fom", "ocra_mvc_mean",
                                          "ocra_frequency", "mvc_pct")]
            keys += [f"region:{s}_{j}" for j in ("shoulder", "elbow", "wrist", "hand")]
            keys += [f"torque_share:{s}_{j}" for j in ("shoulder", "elbow", "wrist")]
        return keys

    def display_frame(self) -> dict[str, Any]:
        """Compact state of every worker for one dashboard update (JSON-ready).

        Built at the display rate on the service's loop, between two ticks: its cost delays
        the next datagrams, so it stays linear in the workers and light — the raised
        warnings are grouped by worker once, angles and positions converted row by row
        (one ``tolist``, None only where a value is not finite; angles to 0.01°, positions
        to 0.1 mm), the zones' bounds and
        labels left to :meth:`model_info` (the exposure sends its seconds only), and only
        the parts that may hold numpy values (OCRA breakdown, heading warnings, the cobot)
        go through :func:`~ergocap.io.jsonable.jsonable`.
        """
        active = self._active_by_worker()
        now_s = int(time.monotonic())
        out = {name: self._display_worker(name, w, active, now_s) for name, w in self.pipeline.workers.items()}
        return self._frame_message(out)

    def _active_by_worker(self) -> dict[str, list[dict[str, Any]]]:
        active: dict[str, list[dict[str, Any]]] = {}
        for a in self.alerts.active():
            active.setdefault(a["worker"], []).append({k: a[k] for k in ("rule", "episode", "severity", "message")})
        return active

    def _frame_message(self, workers: Any) -> dict[str, Any]:
        msg = {"type": "frame", "time": time.time(), "workers": workers, "source_done": self.source_done}
        if self.cobot_view is not None:  # ergocap.robot.dashboard.cobot_view of a running controller
            msg["cobot"] = jsonable(self.cobot_view())
        return msg

    def _display_worker(self, name: str, w: Any, active: dict[str, list[dict[str, Any]]], now_s: int) -> dict[str, Any]:
        """One worker's part of :meth:`display_frame`."""
        f = w.last
        d: dict[str, Any] = {"calibrated": w.model is not None, "frames": int(w.frames),
                             "lost": int(w.frames_lost), "late": int(w.frames_late)}
        if f is not None:
            d["t"] = finite_or_none(f.sample_time_s)
            d["valid"] = np.asarray(f.valid, dtype=bool).tolist()
            if f.angles_rad is not None:
                # A display's precision (0.01°, 0.1 mm): half the bytes to encode and send.
                d["angles_deg"] = _finite_list(np.round(np.degrees(f.angles_rad), 2))
                d["positions"] = _finite_list(np.round(np.asarray(f.positions_m, dtype=float), 4))
            d["scores"] = {k: finite_or_none(v) for k, v in {**w.scores_running, **f.scores}.items()}
        exp = w.exposure()
        if exp is not None:
            d["exposure"] = exp.times_dict()
        d["active_alerts"] = active.get(name, [])
        oc = w.ocra or {}
        # The OCRA figures change once a chunk (a second): sent about once a second, not
        # with every display frame (fifty workers' lights at 20 Hz would be most of the traffic).
        if oc and self._ocra_sent.get(name) != now_s:
            self._ocra_sent[name] = now_s
            d["ocra"] = jsonable({"regions": {k: {x: v[x] for x in ("label", "level", "light", "why")}
                                              for k, v in oc.get("regions", {}).items()},
                                  "index": {side: {"ocra_index": v["ocra_index"], "risk_band": v["risk_band"]}
                                            for side, v in (oc.get("index") or {}).items() if isinstance(v, dict)},
                                  "index_error": (oc.get("index") or {}).get("error")})
        d["coverage"] = w.frames / (w.frames + w.frames_lost) if w.frames + w.frames_lost else None
        if w.heading is not None:  # what the heading method could not correct, by sensor and time span
            hw = w.heading.warnings()
            if hw:
                d["heading_warnings"] = jsonable(hw)
        if w.heading_error:
            d["heading_error"] = w.heading_error
        return d

    def display_slices(self, slices: int) -> Any:
        """:meth:`display_frame` as JSON text, built in ``slices`` steps.

        A generator: each ``next()`` builds and encodes the next share of the workers (their
        state as of that step) and yields None; the last step yields the whole message's
        text. The broadcast loop runs one step per wake-up, so that fifty workers' message
        costs the loop a few short steps between ticks instead of one long stall that the
        next datagrams would wait behind.
        """
        names = list(self.pipeline.workers)
        per = max(1, math.ceil(len(names) / max(1, slices)))
        active = self._active_by_worker()
        now_s = int(time.monotonic())
        parts: list[str] = []
        for i in range(0, len(names), per):
            for name in names[i:i + per]:
                w = self.pipeline.workers.get(name)
                if w is not None:
                    parts.append(json.dumps(name) + ": " + json.dumps(self._display_worker(name, w, active, now_s)))
            if i + per < len(names):
                yield None
        text = json.dumps(self._frame_message(None))
        head, sep, tail = text.partition('"workers": null')
        yield head + '"workers": {' + ", ".join(parts) + "}" + tail

    async def broadcast_loop(self) -> None:
        """Push warnings at once and worker frames at the display rate to every dashboard."""
        period = 1.0 / max(self.settings.display_hz, 0.5)
        # The worker frame is built in steps of about 8 ms of the period (display_slices),
        # one per wake-up: a step per tick or two, never the whole fleet's message at once.
        steps = max(1, min(16, int(period / 0.008)))
        wake = min(period, 0.05) / steps
        next_frame = 0.0
        building = None
        while True:
            await asyncio.sleep(wake)
            texts = []
            if self._alert_queue:
                msgs, self._alert_queue = self._alert_queue, []
                texts = [json.dumps(m) for m in msgs]
            now = time.monotonic()
            if building is None and self.clients and now >= next_frame:
                next_frame = now + period
                building = self.display_slices(steps)
            if building is not None:
                text = next(building, None)
                if text is not None:
                    texts.append(text)
                    building = None
            if not self.clients or not texts:
                continue
            for ws in list(self.clients):
                try:
                    for t in texts:
                        await ws.send_text(t)
                except Exception:
                    self.clients.discard(ws)

    def prepare(self) -> bool:
        """Load, before the first frame, what the ticks would otherwise run slower without:
        the compiled motion kernel (extra ``fast``: numba), which :func:`ergocap.kinematics.solve`
        then runs for every tick — one loop over the tick's frames instead of ~40 array
        operations, the largest part of a 50-suit tick (``docs/performance.md``) — and the
        compiled RULA and REBA scorers (:mod:`ergocap.ergonomics._compiled`). Its import
        and first call cost about a second of start-up, paid before the service's own
        source is opened (with an injected source, in :meth:`start`). True when it is loaded.

        It also moves every object alive after start-up (modules, models, tables: ~150 000
        of them) out of the garbage collector's way (:func:`gc.freeze`, undone by :meth:`stop`):
        a full collection then walks only what the stream made since, instead of stalling
        one tick ~100 ms.
        """
        from ..ergonomics import _compiled as _scorers
        from ..kinematics import _compiled

        was_loaded = _compiled.loaded()
        try:
            if not _compiled.preload():
                return False
            _scorers.preload()  # RULA and REBA of every side of a tick in one call each
            if not was_loaded:
                self._warm_kernel()
            return True
        finally:
            gc.freeze()

    def _warm_kernel(self) -> None:
        from ..kinematics.motion import build_model, solve
        from ..live.engine import identity_calibration

        # numba compiles (or reads its cache) on the first call: one gap frame does it here.
        model = build_model(self.body, identity_calibration(self.body.segments))
        solve(model, np.full((1, len(self.body.segments), 4), np.nan), compiled=True)

    async def start(self) -> None:
        """Start the source and broadcast tasks (the compiled kernel loaded first, :meth:`prepare`)."""
        self.prepare()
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
        close = getattr(self.pipeline, "close", None)  # the Ray engine's actors
        if close is not None:
            close()
        gc.unfreeze()  # what start-up froze (prepare) is the collector's again once the service is stopped

    # -- metrics ------------------------------------------------------------------------------
    def metrics_text(self) -> str:
        """Prometheus text exposition (:func:`ergocap.service.metrics.metrics_text`)."""
        return metrics_text(self)
