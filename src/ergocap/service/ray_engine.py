"""``ergocap serve --engine ray``: the workers' live pipelines as Ray actors behind the same service.

The service (:class:`~ergocap.service.live_service.LiveService`) keeps its sources,
warnings, recorder, dashboard and ``/metrics``; only its engine changes. Instead of one
:class:`~ergocap.live.LivePipeline` in the service process, :class:`RayLivePipeline`
spreads the workers over N Ray actors, each holding a ``LivePipeline`` built by the
same :meth:`Pipeline.live <ergocap.pipeline.Pipeline.live>` — the same stages, so the
same numbers — for the workers assigned to it (by first appearance, round robin):

- packets are queued per actor as they arrive; each service tick sends every actor its
  batch in one call, the actors process their batches in parallel (ingest, heading,
  kinematics, exposure, RULA/REBA, OCRA, the running figures) and return the frames and
  the state the service reads (:class:`WorkerView`);
- the service side keeps one :class:`RemoteWorker` per worker with the attributes the
  warnings, the dashboard and the HTTP endpoints read from a
  :class:`~ergocap.live.worker.WorkerState` (frames, losses, last frame, running
  scores, exposure), and the counters of every actor summed in :attr:`RayLivePipeline.stats`;
- a worker snapshot (``/api/workers/NAME``) and a live calibration go to its actor.

What it buys: the kinematics and scores of many suits on all the cluster's cores (or
several machines) while the service process only moves packets. What it costs: one
round trip to the actors per tick (about a millisecond on one machine), in the latency
``/metrics`` reports. Not run on actors: the live loads stage (an F/T stream) — the
service refuses the combination with a one-line error.
"""

from __future__ import annotations

import itertools
import math
import os
from dataclasses import dataclass, field, fields
from typing import Any, Mapping, Sequence

from ..errors import ConfigError
from ..fleet.engines import ray_connect
from ..io.packets import SensorPacket
from ..live.frames import FrameResult, PipelineStats
from ..pipeline import Pipeline

__all__ = ["RayLivePipeline", "PipelineActor", "WorkerView", "RemoteWorker", "HeadingView", "ModelInfo", "ray_pipeline"]


@dataclass(frozen=True)
class ModelInfo:
    """What the service reads of a worker's kinematics model (the model itself stays in its actor)."""

    segments: tuple[str, ...]
    angle_names: tuple[str, ...]
    point_names: tuple[str, ...]


@dataclass
class WorkerView:
    """A worker's state after an actor's tick, as the service reads it (picklable, small)."""

    name: str
    rate_hz: float | None
    frames: int
    frames_lost: int
    frames_late: int
    last_arrival_s: float
    scores_running: dict[str, float]
    ocra: dict[str, Any]
    exposure: Any
    heading: Any
    heading_warnings: list[Any] = field(default_factory=list)  # the heading stream's warnings (dashboard)
    heading_error: str | None = None
    model: ModelInfo | None = None  # sent when it changed (a new calibration), else None
    model_changed: bool = False


class PipelineActor:
    """One actor's share of the workers: a full live engine (run as ``ray.remote(PipelineActor)``).

    Parameters
    ----------
    spec : Pipeline
        The service's pipeline (suit, body, calibration, live configuration, task).
    live : dict
        Keywords of :meth:`Pipeline.live` (``sensor_segments``, ``collect``).
    """

    def __init__(self, spec: Pipeline, live: Mapping[str, Any]) -> None:
        self.engine = spec.live(**dict(live))
        self._sent_model: dict[str, int] = {}

    def pid(self) -> int:
        return os.getpid()

    def _views(self, names: Sequence[str]) -> dict[str, WorkerView]:
        out = {}
        for n in names:
            w = self.engine.workers.get(n)
            if w is None:
                continue
            mid = id(w.model) if w.model is not None else 0
            changed = self._sent_model.get(n) != mid
            self._sent_model[n] = mid
            info = None
            if changed and w.model is not None:
                info = ModelInfo(tuple(w.model.segments), tuple(w.model.angle_names), tuple(w.model.point_names))
            out[n] = WorkerView(n, w.rate_hz, w.frames, w.frames_lost, w.frames_late, w.last_arrival_s,
                                dict(w.scores_running), dict(w.ocra), w.exposure(), w.heading_spec,
                                list(w.heading.warnings()) if w.heading is not None else [], w.heading_error,
                                info, changed)
        return out

    def process(self, packets: Sequence[SensorPacket], drain: bool = False,
                finish: bool = False) -> tuple[list[FrameResult], dict[str, WorkerView], PipelineStats]:
        """Ingest a tick's packets, process them; the frames, the touched workers' views, the counters."""
        eng = self.engine
        if len(packets) > 1:
            eng.ingest_many(packets)
        elif packets:
            eng.ingest(packets[0])
        if drain:
            eng.drain()
        frames = eng.flush()  # runs the background stages too (defer_background is off here)
        if finish:
            eng.finish_stages()
        names = list(eng.workers) if (drain or finish) else list(dict.fromkeys(p.worker for p in packets))
        return frames, self._views(names), eng.stats

    def snapshot(self, worker: str) -> dict[str, Any]:
        return self.engine.snapshot(worker)

    def coverage(self, worker: str) -> dict[str, Any]:
        return self.engine.workers[worker].coverage()

    def set_calibration(self, worker: str, calibration: Any) -> dict[str, WorkerView]:
        self.engine.set_calibration(worker, calibration)
        return self._views([worker])


@dataclass(frozen=True)
class HeadingView:
    """What the service reads of a worker's heading stream: its warnings, as of the last tick."""

    items: tuple[Any, ...] = ()

    def warnings(self) -> list[Any]:
        return list(self.items)


@dataclass
class RemoteWorker:
    """The service side of a worker whose pipeline runs in an actor (what the service reads)."""

    name: str
    owner: Any = field(repr=False, default=None)
    rate_hz: float | None = None
    frames: int = 0
    frames_lost: int = 0
    frames_late: int = 0
    last_arrival_s: float = -math.inf
    last: FrameResult | None = None
    scores_running: dict[str, float] = field(default_factory=dict)
    ocra: dict[str, Any] = field(default_factory=dict)
    model: ModelInfo | None = None
    heading_spec: Any = None
    heading: HeadingView | None = None
    heading_error: str | None = None
    capture: list[FrameResult] | None = None  # a live calibration window (filled service side)
    _exposure: Any = None

    def exposure(self) -> Any:
        return self._exposure

    def coverage(self) -> dict[str, Any]:
        return self.owner._get(self.owner._actor(self.name).coverage.remote(self.name))

    def update(self, v: WorkerView, intern: Any) -> None:
        self.rate_hz, self.frames, self.frames_lost, self.frames_late = v.rate_hz, v.frames, v.frames_lost, v.frames_late
        self.last_arrival_s = v.last_arrival_s
        self.scores_running, self.ocra, self._exposure, self.heading_spec = v.scores_running, v.ocra, v.exposure, v.heading
        self.heading, self.heading_error = HeadingView(tuple(v.heading_warnings)), v.heading_error
        if v.model_changed:
            self.model = intern(v.model)


class RayLivePipeline:
    """A :class:`~ergocap.live.LivePipeline` stand-in whose workers run in Ray actors (module docstring).

    Parameters
    ----------
    spec : Pipeline
    ray : module
        The connected ``ray`` module.
    actors : int, optional
        Number of actors (default the cluster's CPUs, at least 1).
    sensor_segments, loads, collect
        As :meth:`Pipeline.live`; a loads stage is refused (see the module docstring).
    """

    def __init__(self, spec: Pipeline, ray: Any, actors: int | None = None, *, sensor_segments: Mapping[str, str] | None = None,
                 loads: Any = None, collect: bool = False) -> None:
        if loads is not None or spec.live_config.loads is not None:
            raise ConfigError("--engine ray does not run the live loads stage (an F/T stream, [loads]): "
                              "use --engine local for joint loads")
        self.ray = ray
        live = {"sensor_segments": dict(sensor_segments or {}) or None, "collect": collect}
        # A local engine that is never fed: the model description the dashboard and calibrations read.
        self._template = spec.live(**live)
        t = self._template
        self.suit, self.body, self.config, self.calibration = t.suit, t.body, t.config, t.calibration
        self.segments, self.angle_names, self.point_names, self.bones = t.segments, t.angle_names, t.point_names, t.bones
        self.score_stages: list[Any] = []
        self.loads_stage = None
        self.ocra_stage = None
        self.defer_background = False  # the actors run their background stages themselves
        n = actors or max(1, int(ray.cluster_resources().get("CPU", 1)))
        cls = ray.remote(num_cpus=0)(PipelineActor)  # CPU 0: actors share the cores (the service's ticks are light)
        self.actors = [cls.remote(spec, live) for _ in range(n)]
        self.actor_pids = self._get([a.pid.remote() for a in self.actors])
        self.workers: dict[str, RemoteWorker] = {}
        self.stats = PipelineStats()
        self._seen_stats = [PipelineStats() for _ in self.actors]
        self._assign: dict[str, int] = {}
        self._rr = itertools.cycle(range(n))
        self._queue: list[list[SensorPacket]] = [[] for _ in self.actors]
        self._pending = 0
        self._oldest: float | None = None
        self._drain = False
        self._names: dict[tuple[str, ...], ModelInfo] = {}

    # -- plumbing --------------------------------------------------------------------------------
    def _get(self, ref: Any) -> Any:
        return self.ray.get(ref)

    def _index(self, worker: str) -> int:
        k = self._assign.get(worker)
        if k is None:
            k = self._assign[worker] = next(self._rr)
        return k

    def _actor(self, worker: str) -> Any:
        return self.actors[self._index(worker)]

    def _intern(self, info: ModelInfo | None) -> ModelInfo | None:
        # One object per distinct model: the warning rules are compiled once per angle-name tuple.
        if info is None:
            return None
        return self._names.setdefault(info.angle_names, info)

    def worker(self, name: str) -> RemoteWorker:
        """The service-side state of a worker, created on first use."""
        w = self.workers.get(name)
        if w is None:
            w = self.workers[name] = RemoteWorker(name, owner=self)
            self._index(name)
        return w

    def _absorb(self, k: int, views: Mapping[str, WorkerView], stats: PipelineStats) -> None:
        for n, v in views.items():
            self.worker(n).update(v, self._intern)
        seen = self._seen_stats[k]
        for f in fields(PipelineStats):  # add what the actor counted since last time; the service's own counts stay
            new = getattr(stats, f.name)
            setattr(self.stats, f.name, getattr(self.stats, f.name) + new - getattr(seen, f.name))
        self._seen_stats[k] = stats

    # -- the LivePipeline interface the service drives ----------------------------------------------
    def ingest(self, pkt: SensorPacket) -> None:
        """Queue a packet for its worker's actor (sent at the next :meth:`flush`)."""
        try:
            k = self._index(pkt.worker if type(pkt.worker) is str else str(pkt.worker))
        except Exception:  # noqa: BLE001 - a packet without a usable worker is malformed, as the engine counts it
            self.stats.dropped_malformed += 1
            return
        self._queue[k].append(pkt)
        self._pending += 1
        if self._oldest is None:
            self._oldest = float(pkt.arrival_time_s)

    def ingest_many(self, packets: Sequence[SensorPacket], quat: Any = None) -> None:
        for p in packets:
            self.ingest(p)

    @property
    def pending(self) -> int:
        return self._pending

    @property
    def oldest_pending_arrival_s(self) -> float | None:
        return self._oldest

    def ready_to_flush(self, now: float, gather_s: float, active_s: float = 0.5) -> bool:
        """Flush when anything is queued: the actors batch per call themselves."""
        return self._pending > 0

    def _round(self, drain: bool = False, finish: bool = False) -> list[FrameResult]:
        batches, self._queue = self._queue, [[] for _ in self.actors]
        self._pending, self._oldest = 0, None
        calls = [(k, a.process.remote(b, drain, finish)) for k, (a, b) in enumerate(zip(self.actors, batches))
                 if b or drain or finish]
        if not calls:
            return []
        results = self._get([r for _, r in calls])
        frames: list[FrameResult] = []
        for (k, _), (fs, views, stats) in zip(calls, results):
            self._absorb(k, views, stats)
            frames.extend(fs)
        frames.sort(key=lambda f: f.arrival_time_s)
        for f in frames:  # the per-frame bookkeeping the service reads off the worker
            w = self.worker(f.worker)
            if not f.late and (w.last is None or f.counter >= w.last.counter):
                w.last = f
            if w.capture is not None and not f.late:
                w.capture.append(f)
        return frames

    def flush(self) -> list[FrameResult]:
        """Send every actor its queued packets; the frames they processed, in arrival order."""
        if not (self._pending or self._drain):
            return []
        drain, self._drain = self._drain, False
        return self._round(drain)

    def drain(self) -> None:
        """End of stream: the next round completes every frame still waiting for sensors."""
        self._drain = True

    def finish_stages(self) -> None:
        """Bring every actor's running figures up to its last frame."""
        drain, self._drain = self._drain, False
        self._round(drain=drain, finish=True)

    def run_background(self) -> None:
        """Nothing to do here: each actor runs its background stages after its tick."""

    def snapshot(self, worker: str) -> dict[str, Any]:
        """The worker's snapshot, from its actor."""
        return self._get(self._actor(worker).snapshot.remote(worker))

    def set_calibration(self, worker: str, calibration: Any) -> None:
        """Install a (live) calibration in the worker's actor."""
        self._absorb_views(self._get(self._actor(worker).set_calibration.remote(worker, calibration)))

    def _absorb_views(self, views: Mapping[str, WorkerView]) -> None:
        for n, v in views.items():
            self.worker(n).update(v, self._intern)

    def close(self) -> None:
        """End the actors."""
        for a in self.actors:
            try:
                self.ray.kill(a)
            except Exception:  # noqa: BLE001 - a cluster already gone
                pass
        self.actors = []


def ray_pipeline(spec: Pipeline, extra: Mapping[str, Any], **live: Any) -> RayLivePipeline:
    """The service's engine for ``--engine ray``: connect (``extra["ray_address"]``, else a local
    cluster of ``extra["ray_num_cpus"]`` CPUs) and start ``extra["ray_actors"]`` actors."""
    ray, _ = ray_connect(extra.get("ray_address"), extra.get("ray_num_cpus"))
    return RayLivePipeline(spec, ray, extra.get("ray_actors"), **live)
