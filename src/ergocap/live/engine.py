"""The live engine: packets of many workers in, per-frame kinematics, exposure and scores out.

Per worker and per frame, in this order:

1. **Validation.** A quaternion row that is NaN or whose norm is further than
   ``unit_tolerance`` from 1 becomes a gap (NaN) — it is flagged and counted, never
   turned into a number. Valid rows are renormalised, as the batch readers do.
2. **Order and assembly** (:class:`~ergocap.live.worker.WorkerState`): duplicates are
   dropped; a jump in the counter opens a *missing span*; a late packet that falls in a
   missing span is still processed (it fills its span in the exposure totals) but does
   not move the "current" state or the warning timers. Packets of single sensors are
   assembled into frames by counter.
3. **Heading**: the calibration's heading method, online
   (:func:`ergocap.calibration.domain.heading_stream`), brings the frame into the
   calibration's earth frame — the batch path runs the same stream over the whole take.
4. **Calibration and kinematics**: :func:`ergocap.kinematics.solve`, the batch kernel.
   Frames of all workers ready in the same event-loop tick go through it together
   (one vectorised call per calibration), which keeps 50 suits at 100 Hz cheap.
5. **Running exposure** (posture zones) and the **stages** (loads, RULA/REBA, OCRA), each
   the batch code over the tick's frames.

The engine knows nothing of sockets or HTTP (:mod:`ergocap.service` drives it), and it
is built by :meth:`ergocap.pipeline.Pipeline.live`, which gives it the stages that the
batch commands run.
"""

from __future__ import annotations

import fnmatch
import math
import time
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from ..body.model import SEGMENTS, BodyModel
from ..calibration.artifact import BodyCalibration, SegmentCalibration
from ..calibration.domain import CalibrationDomain, HeadingSpec, suit_heading
from ..frames import SENSOR_FUSION
from ..io.jsonable import finite_or_none, jsonable
from ..io.packets import SensorPacket
from ..io.suit import Suit
from ..kinematics.conditioning import ScoringAngles
from ..kinematics.motion import KinematicsModel, build_model, solve
from .config import LiveConfig
from .exposure import ExposureModel, ExposureStore
from .frames import FrameResult, PipelineStats, validate_quats
from .worker import MAX_HEADING_GAP_ROWS, Partial, WorkerModels, WorkerState, stack_raw

__all__ = ["LivePipeline", "identity_calibration", "skeleton_bones", "ScoreStage"]

Array = NDArray[np.float64]

#: A stage: ``stage(workers, frames, angles (B, D), angle names)`` once per tick, one entry
#: per frame (a worker may appear several times, in counter order); it fills
#: ``FrameResult.scores`` and the workers' running figures. A stage may also have
#: ``run_due()`` (background work after the tick) and ``finish(worker)`` (end of stream).
ScoreStage = Callable[[Sequence[WorkerState], Sequence[FrameResult], Array, Sequence[str]], None]

_RAW = ("acc", "gyr", "mag")
#: Longest worker name accepted (a name is a dictionary key, a JSON field and a topic).
MAX_WORKER_NAME = 128
#: A live calibration window keeps at most this many frames (ten minutes at 100 Hz; a
#: calibration pose lasts seconds): a capture left running cannot grow without bound.
MAX_CAPTURE_FRAMES = 60_000


def identity_calibration(segments: Sequence[str], body_frame: str = "BCS") -> BodyCalibration:
    """Every ``q_TRF_BCS`` and ``q_ECS_VCS`` the identity.

    ``body_frame="BCS"``: the calibration of segment-level streams (MVN), whose
    orientations are of the segments already. ``"TRF"``: IMUs mounted with their axes
    along the segment frames, in an earth frame that is the VCS (simulated suits, tests).
    """
    ident = np.array([1.0, 0.0, 0.0, 0.0])
    return BodyCalibration(ident.copy(), {s: SegmentCalibration(ident.copy(), "sender") for s in segments},
                           vcs={"from": "sender (segment-level stream)" if body_frame == "BCS" else "identity"},
                           domain=CalibrationDomain(SENSOR_FUSION, HeadingSpec("none"), body_frame))


def skeleton_bones(body: BodyModel, point_names: Sequence[str]) -> list[tuple[int, int]]:
    """Pairs of point indices to draw as bones (segment origin → end, parent origin → child origin)."""
    names = list(point_names)
    idx = {n: i for i, n in enumerate(names)}
    bones: list[tuple[int, int]] = []
    for s in body.segments:
        d = SEGMENTS[s]
        o = idx.get(d.origin_joint)
        e = idx.get(d.end_point)
        if o is not None and e is not None:
            bones.append((o, e))
        p = body.parents.get(s)
        if p is not None and o is not None:
            po = idx.get(SEGMENTS[p].origin_joint)
            if SEGMENTS[p].end_point != d.origin_joint and po is not None:
                bones.append((po, o))
    return bones


class LivePipeline:
    """The per-frame pipeline for every worker of a service.

    Parameters
    ----------
    suit : Suit
        Segments and sensor ids (ids or globs; ``sensor_segments`` overrides). Its
        heading method applies to workers without a calibration.
    body : BodyModel
    calibration : BodyCalibration or None
        Shared starting calibration; None means "calibrate live" (frames are validated,
        counted and recorded, and produce no angles until a calibration is set).
    config : LiveConfig, optional
    sensor_segments : mapping of str to str, optional
        Sensor id → segment, when the suit's patterns are file-name globs (replay of a
        per-sensor export) or the source knows better.
    score_stages : sequence of ScoreStage, optional
        The stages after kinematics (:meth:`ergocap.pipeline.Pipeline.live` passes the
        loads, RULA/REBA and OCRA stages that the batch commands use).
    clock : callable
        ``time.monotonic`` (replaced in tests).
    """

    def __init__(
        self,
        suit: Suit,
        body: BodyModel,
        calibration: BodyCalibration | None = None,
        config: LiveConfig | None = None,
        sensor_segments: Mapping[str, str] | None = None,
        score_stages: Sequence[ScoreStage] = (),
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.suit = suit
        self.body = body
        self.config = config or LiveConfig()
        self.segments: tuple[str, ...] = body.segments
        self.calibration = calibration
        self.stats = PipelineStats()
        self.workers: dict[str, WorkerState] = {}
        self.score_stages = list(score_stages)
        self._background = [st for st in self.score_stages if hasattr(st, "run_due")]
        #: True: :meth:`flush` leaves :meth:`run_background` to the caller (the service).
        self.defer_background = False
        self.clock = clock
        self.sensor_segments = dict(sensor_segments or {})
        self._sensor_cache: dict[str, int | None] = {}
        self._allowed: dict[str, bool] = {}
        self._models: dict[int, tuple[BodyCalibration, KinematicsModel]] = {}
        self._exposures: dict[int, ExposureModel] = {}
        self._scoring: dict[int, ScoringAngles] = {}
        self._stores: dict[int, tuple[ExposureModel, ExposureStore]] = {}
        self._ready: list[tuple[WorkerState, FrameResult]] = []
        self._ident = identity_calibration(self.segments)
        self._seg_index = {s: i for i, s in enumerate(self.segments)}
        self._row_cache: dict[tuple[str, ...], tuple[NDArray[np.int64], NDArray[np.int64], int, Any]] = {}
        self._suit_heading = suit_heading(suit)
        self.worker_models = WorkerModels(self._model_for, self._exposure_for, self._exposure_store,
                                          self._heading_for, self.segments, self.config.rate_hz, suit,
                                          jump_frames=self.config.reset_frames,
                                          confirm_frames=self.config.epoch_confirm_frames)
        probe = self._model_for(self._ident)
        self.angle_names: tuple[str, ...] = probe.angle_names
        self.point_names: tuple[str, ...] = probe.point_names
        self.bones = skeleton_bones(body, self.point_names)

    # -- shared models -------------------------------------------------------------------------
    def _model_for(self, calibration: BodyCalibration) -> KinematicsModel:
        # Keyed by identity, the calibration kept alive with its model so that the id is
        # never reused: workers sharing one calibration share one model, hence one batch.
        hit = self._models.get(id(calibration))
        if hit is None:
            hit = (calibration, build_model(self.body, calibration))
            self._models[id(calibration)] = hit
        return hit[1]

    def _exposure_for(self, model: KinematicsModel) -> ExposureModel:
        e = self._exposures.get(id(model))
        if e is None:
            e = ExposureModel.build(self.config.zones, model.angle_names)
            self._exposures[id(model)] = e
        return e

    def _scoring_for(self, model: KinematicsModel) -> ScoringAngles:
        sc = self._scoring.get(id(model))
        if sc is None:
            sc = self._scoring[id(model)] = ScoringAngles(model.angle_names)
        return sc

    def _exposure_store(self, em: ExposureModel) -> ExposureStore:
        hit = self._stores.get(id(em))
        if hit is None:
            hit = (em, ExposureStore(em.n_slots, len(em.specs)))
            self._stores[id(em)] = hit
        return hit[1]

    def _heading_for(self, calibration: BodyCalibration | None) -> HeadingSpec:
        return calibration.domain.heading if calibration is not None else self._suit_heading

    def worker(self, name: str) -> WorkerState:
        """The state of a worker, created on first use."""
        w = self.workers.get(name)
        if w is None:
            w = WorkerState(name, self.worker_models, self.calibration)
            self.workers[name] = w
        return w

    def set_calibration(self, worker: str, calibration: BodyCalibration) -> None:
        """Install a (live) calibration for one worker."""
        self.worker(worker).set_calibration(calibration)

    # -- sensor mapping ------------------------------------------------------------------------
    def _segment_of(self, sensor: str) -> int | None:
        try:
            return self._sensor_cache[sensor]
        except KeyError:
            pass
        seg = self.sensor_segments.get(sensor)
        if seg is None:
            if sensor in self._seg_index:  # segment-level streams and simulated suits name segments
                seg = sensor
            else:
                for s, pat in self.suit.segments.items():
                    if sensor == pat or fnmatch.fnmatchcase(sensor, pat):
                        seg = s
                        break
        out = self._seg_index.get(seg) if seg is not None else None
        if len(self._sensor_cache) < 4096:  # bounded: garbage may name a new sensor in every packet
            self._sensor_cache[sensor] = out
        return out

    def _rows(self, sensors: tuple[str, ...]) -> tuple[NDArray[np.int64], NDArray[np.int64], int, NDArray[np.int64] | None]:
        """Packet rows of known sensors, their segment indices, the unknown count, and the
        row order that makes a whole-suit packet a frame in segment order (None if partial).
        Cached: a suit sends the same sensor tuple every frame."""
        r = self._row_cache.get(sensors)
        if r is None:
            rows, segs = [], []
            unknown = 0
            for i, s in enumerate(sensors):
                k = self._segment_of(s)
                if k is None:
                    unknown += 1
                else:
                    rows.append(i)
                    segs.append(k)
            sg = np.array(segs, dtype=int)
            k = len(self.segments)
            if sorted(segs) == list(range(k)):
                whole = np.argsort(sg, kind="stable")
            elif len(sensors) >= 2 and self.config.multi_sensor_packets_are_frames and len(set(segs)) == len(segs):
                whole = sg  # a suit frame with sensors missing: scattered, the missing ones are gaps
            else:
                whole = None
            r = (np.array(rows, dtype=int), sg, unknown, whole)
            if len(self._row_cache) < 4096:
                self._row_cache[sensors] = r
        return r

    def _to_frame(self, x: Array, rows: NDArray[np.int64], n_sensors: int, whole: NDArray[np.int64], width: int) -> Array:
        """Packet rows ``x (S, width)`` of known sensors, scattered into segment order ``(K, width)``."""
        xk = x[rows] if rows.size != n_sensors else x
        if whole.size == len(self.segments):
            return xk[whole]
        out = np.full((len(self.segments), width), np.nan)
        out[whole] = xk
        return out

    # -- ingest ----------------------------------------------------------------------------------
    def ingest(self, pkt: SensorPacket) -> None:
        """Validate one packet and queue the frames it completes (see :meth:`flush`).

        Never raises on bad data: malformed packets, unknown sensors and invalid
        quaternions are counted in :attr:`stats`.
        """
        self._ingest(pkt, None)

    def ingest_many(self, packets: Sequence[SensorPacket], quat: Array | None = None) -> None:
        """:meth:`ingest` for a burst of packets, validating their quaternions in one pass.

        The result is that of ingesting them one by one, in order. Whole-suit packets that
        share one sensor tuple and carry no raw samples (every MVN or simulated suit
        datagram of a tick) are validated and reordered with a handful of array
        operations for the whole burst; anything else goes packet by packet.

        Parameters
        ----------
        packets : sequence of SensorPacket
        quat : numpy.ndarray, shape (B, S, 4), optional
            The packets' quaternions already stacked (the MVN decoder has them so), so
            that ``quat[b]`` is ``packets[b].quat``.
        """
        n = len(packets)
        fast = None
        if n >= 2:
            try:
                s0 = packets[0].sensors
                if all((p.sensors is s0 or p.sensors == s0) and p.gyr is None and p.acc is None and p.mag is None
                       for p in packets):
                    sensors = tuple(s0)
                    rows, segs, unknown, whole = self._rows(sensors)
                    q = np.asarray(quat if quat is not None else np.stack([p.quat for p in packets]), dtype=float)
                    if whole is not None and rows.size and q.shape == (n, len(sensors), 4):
                        fast = (q, rows, whole)
            except (TypeError, ValueError, AttributeError):
                fast = None
        if fast is None:
            for p in packets:
                self._ingest(p, None)
            return
        q, rows, whole = fast
        qs = q[:, rows] if rows.size != q.shape[1] else q
        qs, bad_nan, bad_nonunit = validate_quats(qs, self.config.unit_tolerance)
        k = len(self.segments)
        if whole.size == k:
            fq = qs[:, whole]
        else:
            fq = np.full((n, k, 4), np.nan)
            fq[:, whole] = qs
        valid = np.isfinite(fq[..., 0])
        all_valid = valid.all(axis=1).tolist()
        if bad_nan is None:
            for b in range(n):
                self._ingest(packets[b], (fq[b], valid[b], all_valid[b], 0, 0))
        else:
            bn, bu = bad_nan.tolist(), bad_nonunit.tolist()
            for b in range(n):
                self._ingest(packets[b], (fq[b], valid[b], all_valid[b], bn[b], bu[b]))

    def _ingest(self, pkt: SensorPacket, pre: tuple[Array, NDArray[np.bool_], bool, int, int] | None) -> None:
        """One packet; ``pre`` = (frame in segment order, valid, all valid, NaN rows, non-unit
        rows) when :meth:`ingest_many` validated it already."""
        st = self.stats
        cfg = self.config
        st.packets += 1
        try:
            sensors = pkt.sensors if type(pkt.sensors) is tuple else tuple(pkt.sensors)
            if pre is None:
                q = np.asarray(pkt.quat, dtype=float)
                if q.shape != (len(sensors), 4) or not sensors:
                    raise ValueError
            counter_in = pkt.counter
            t = float(pkt.sample_time_s)
            arrival = float(pkt.arrival_time_s)
            w_name = pkt.worker if type(pkt.worker) is str else str(pkt.worker)
            if counter_in is not None:
                counter_in = int(counter_in)
            elif not math.isfinite(t):
                raise ValueError
            if len(w_name) > MAX_WORKER_NAME:
                raise ValueError
        except (TypeError, ValueError, AttributeError, OverflowError):
            st.dropped_malformed += 1
            return
        rows, segs, unknown, whole = self._rows(sensors)
        if unknown:
            st.dropped_unknown_sensor += unknown
        if rows.size == 0:
            return
        w = self.workers.get(w_name)
        if w is None:
            # A new worker costs state (its counters, exposure row, stages): only the
            # allowed ones, and not more than the configured number.
            if not self._worker_allowed(w_name):
                st.dropped_unknown_worker += 1
                return
            if len(self.workers) >= cfg.max_workers:
                st.dropped_worker_limit += 1
                return
            w = self.worker(w_name)
            if pkt.segment_level:
                # Segment-level streams (MVN) are calibrated by the sender: no sensor-to-segment step.
                w.set_calibration(self._ident)
        frame_kind = "BCS" if pkt.segment_level else "TRF"
        if w.calibration is not None and w.calibration.domain.body_frame != frame_kind:
            # An IMU calibration does not apply to segment orientations, nor the reverse.
            st.dropped_frame_mismatch += 1
            return
        if counter_in is None:
            # No sender counter: derive one from the time stamp (needs a rate).
            if w.rate_hz is None:
                w.rate_hz = cfg.rate_hz or 100.0
            try:
                counter = int(round(t * w.rate_hz))
            except (OverflowError, ValueError):
                st.dropped_malformed += 1
                return
        else:
            counter = counter_in
        if pre is None:
            q_in = q
        else:
            q_in = None
        item = (pkt, pre, sensors, q_in, t, arrival, rows, segs, whole, frame_kind)
        # The sender's counter -> the worker's: wrap-around, restarts (new epochs), garbage.
        ce = w.counters
        eff = ce.next_frame(counter, t)  # the common case, cheaply: the frame after the newest
        if eff is not None:
            self._place(w, eff, item)
            return
        placed = ce.place(counter, t, item, w.known, w.rate_hz or cfg.rate_hz, arrival)
        for why, _ in placed.dropped:
            if why == "duplicate":
                st.dropped_duplicate += 1
            else:
                st.counter_rejected += 1
        if placed.wrapped:
            st.counter_wraps += 1
        if placed.new_epoch and placed.accept:
            st.counter_resets += 1
            first = placed.accept[0]
            for c, p in w.restart(first[0], first[1][4], cfg.max_gap_spans):
                self._queue_partial(w, c, p, p.late)
        for eff, it in placed.accept:
            self._place(w, eff, it)

    def _worker_allowed(self, name: str) -> bool:
        allow = self.config.workers
        if allow is None:
            return True
        hit = self._allowed.get(name)
        if hit is None:
            hit = any(name == a or fnmatch.fnmatchcase(name, a) for a in allow)
            if len(self._allowed) < 4096:
                self._allowed[name] = hit
        return hit

    def _place(self, w: WorkerState, counter: int, item: tuple) -> None:
        """A packet placed at (worker) counter ``counter``: order, validation, assembly, queue."""
        pkt, pre, sensors, q, t, arrival, rows, segs, whole, frame_kind = item
        st = self.stats
        cfg = self.config
        # Ordering by counter first: duplicates and too-late packets go before any work.
        state = w.classify(counter, cfg.late_frames)
        if w.c_max is None:
            w.start(counter)
        elif state == "too_late":
            st.dropped_late += 1
            return
        elif state == "duplicate":
            st.dropped_duplicate += 1
            return
        # Validation is counted for accepted packets only: a duplicate is not counted twice.
        if pre is None:
            qs, bn, bu = validate_quats(q[rows] if rows.size != len(sensors) else q, cfg.unit_tolerance)
            if bn is not None:
                st.quat_nan += int(bn)
                st.quat_nonunit += int(bu)
            fq = valid = None
        else:
            fq, valid, all_valid, bn, bu = pre
            if bn or bu:
                st.quat_nan += bn
                st.quat_nonunit += bu
        if state == "new":
            w.observe_rate(counter, t)
        late = state == "late"
        if whole is not None and state != "partial":
            self._enter(w, counter, state)
            if fq is None:
                fq = self._to_frame(qs, np.arange(qs.shape[0]), qs.shape[0], whole, 4)
                f = self._queue(w, counter, t, arrival, fq, late, frame_kind)
                for name in _RAW:
                    x = getattr(pkt, name)
                    if x is not None:
                        x = np.asarray(x, dtype=float)
                        if x.shape == (len(sensors), 3):  # the same row mapping as the quaternions
                            setattr(f, name + "_TRF", self._to_frame(x, rows, len(sensors), whole, 3))
            else:
                self._ready.append((w, FrameResult(w.name, counter, t, arrival, valid, fq, late, all_valid, frame_kind)))
        else:
            if fq is not None:
                qs = fq[segs]  # back to packet-row order (fq[segs[i]] is row i)
            p = w.partials.get(counter)
            if p is None:
                p = Partial(len(self.segments), late)
                w.partials[counter] = p
                self._enter(w, counter, state)
            elif p.filled[segs].all():
                st.dropped_duplicate += 1
                return
            p.q[segs] = qs
            p.filled[segs] = True
            p.sample_time_s = t
            p.arrival_time_s = max(p.arrival_time_s, arrival)
            for name in _RAW:
                x = getattr(pkt, name)
                if x is not None and np.shape(x) == (len(sensors), 3):
                    if p.raw is None:
                        p.raw = {}
                    buf = p.raw.setdefault(name, np.full((len(self.segments), 3), np.nan))
                    buf[segs] = np.asarray(x, dtype=float)[rows]
            if p.filled.all():
                del w.partials[counter]
                self._queue_partial(w, counter, p, p.late)
        if w.partials:
            for c, p in w.expire_partials(cfg.assembly_frames):
                self._queue_partial(w, c, p, p.late)

    def _enter(self, w: WorkerState, counter: int, state: str) -> None:
        if state == "new":
            self.stats.frames_lost += w.advance(counter, self.config.late_frames, self.config.max_gap_spans)
        elif state == "late":
            w.fill_missing(counter)
            self.stats.frames_lost -= 1

    def _queue(self, w: WorkerState, counter: int, t: float, arrival: float, q: Array, late: bool,
               body_frame: str) -> FrameResult:
        valid = np.isfinite(q[:, 0])
        f = FrameResult(w.name, counter, t, arrival, valid, q, late, bool(valid.all()), body_frame)
        self._ready.append((w, f))
        return f

    def _queue_partial(self, w: WorkerState, counter: int, p: Partial, late: bool) -> None:
        kind = w.calibration.domain.body_frame if w.calibration is not None else "TRF"
        f = self._queue(w, counter, p.sample_time_s, p.arrival_time_s, p.q, late, kind)
        if p.raw:
            for name, x in p.raw.items():
                setattr(f, name + "_TRF", x)

    def finish_stages(self) -> None:
        """Bring every stage's running figures up to the last processed frame (OCRA chunks,
        the loads filter's last half-window)."""
        self.run_background()
        for st in self.score_stages:
            fin = getattr(st, "finish", None)
            if fin is not None:
                for w in self.workers.values():
                    fin(w)

    def drain(self) -> None:
        """End of stream: complete every frame still waiting for sensors."""
        for w in self.workers.values():
            for c, p in w.drain():
                self._queue_partial(w, c, p, False)

    # -- flush -------------------------------------------------------------------------------------
    @property
    def pending(self) -> int:
        """Frames queued for the next :meth:`flush`."""
        return len(self._ready)

    def ready_to_flush(self, now: float, gather_s: float, active_s: float = 0.5) -> bool:
        """Whether the queued frames should be processed now rather than wait for more.

        True when every worker that sent a frame in the last ``active_s`` seconds has one
        queued (the tick is complete: workers streamed by one host arrive together), or
        when the oldest queued frame arrived ``gather_s`` ago or more. Waiting for the
        rest of a tick costs the first frames a fraction of a millisecond and saves a
        whole extra pass of the kernels, whose cost is mostly per call, not per frame.
        """
        ready = self._ready
        if not ready:
            return False
        if gather_s <= 0 or now - ready[0][1].arrival_time_s >= gather_s:
            return True
        queued = {id(w) for w, _ in ready}
        horizon = now - active_s
        for w in self.workers.values():
            if id(w) not in queued and w.last_arrival_s >= horizon:
                return False
        return True

    @property
    def oldest_pending_arrival_s(self) -> float | None:
        """Arrival time of the first queued frame (None when nothing is queued)."""
        return self._ready[0][1].arrival_time_s if self._ready else None

    def _align(self, ready: list[tuple[WorkerState, FrameResult]]) -> None:
        """Step 3: every frame into its worker's calibration frame (the heading stream).

        Frames of one worker go through its stream in counter order, with NaN rows for
        the frames lost since the last one (the batch path reads them as gaps too). A
        late frame cannot be fed to a causal filter after newer ones: it stays a gap."""
        per: dict[int, tuple[WorkerState, list[FrameResult]]] = {}
        for w, f in ready:
            spec = w.heading_spec
            if spec is None or spec.method == "none":
                f.q_ECS = f.q_in
                f.earth = w.earth
                continue
            per.setdefault(id(w), (w, []))[1].append(f)
        for w, frames in per.values():
            stream = w.heading_stream()
            k = len(self.segments)
            nanq = np.full((k, 4), np.nan)
            if stream is None:
                for f in frames:
                    f.q_ECS, f.earth = nanq, w.earth
                self.stats.heading_gaps += len(frames)
                continue
            rows_q: list[Array] = []
            rows_t: list[float] = []
            rows_f: list[FrameResult | None] = []
            dt = 1.0 / w.rate_hz if w.rate_hz else 0.0
            for f in frames:
                if f.late or (w.heading_counter is not None and f.counter <= w.heading_counter):
                    f.q_ECS, f.earth = nanq, w.earth
                    self.stats.heading_gaps += 1
                    continue
                if w.heading_counter is not None and f.counter > w.heading_counter + 1:
                    # Lost frames reach the filter as gap rows on the sample clock, as a
                    # recording's missing samples do in the batch path.
                    for i in range(min(f.counter - w.heading_counter - 1, MAX_HEADING_GAP_ROWS)):
                        rows_q.append(nanq)
                        rows_t.append(w.heading_time_s + (i + 1) * dt)
                        rows_f.append(None)
                rows_q.append(f.q_in)
                rows_t.append(f.sample_time_s)
                rows_f.append(f)
                w.heading_counter = f.counter
                w.heading_time_s = f.sample_time_s
            if not rows_q:
                continue
            fr = [f if f is not None else _GAP for f in rows_f]
            out = stream.update(np.asarray(rows_t), np.stack(rows_q), stack_raw(fr, "acc_TRF", k),
                                stack_raw(fr, "gyr_TRF", k), stack_raw(fr, "mag_TRF", k))
            earth = w.earth
            for f, q in zip(rows_f, out):
                if f is not None:
                    f.q_ECS, f.earth = q, earth

    def flush(self) -> list[FrameResult]:
        """Run heading, kinematics, exposure and stages on every queued frame (batched per calibration).

        Returns
        -------
        list of FrameResult
            In arrival order.
        """
        ready, self._ready = self._ready, []
        if not ready:
            return []
        self._align(ready)
        groups: dict[int, list[int]] = {}
        for i, (w, _) in enumerate(ready):
            if w.model is not None:
                groups.setdefault(id(w.model), []).append(i)
        for idxs in groups.values():
            model = ready[idxs[0]][0].model
            gw = [ready[i][0] for i in idxs]
            gf = [ready[i][1] for i in idxs]
            q = np.stack([f.q_ECS for f in gf]) if len(gf) > 1 else gf[0].q_ECS[None]
            qv, ang, pos = solve(model, q)
            for j, f in enumerate(gf):
                f.q_VCS_BCS, f.angles_rad, f.positions_m = qv[j], ang[j], pos[j]
            # The scorers read the angles made robust near a decomposition's lock (as in the
            # batch assessment); the frames keep the kinematics' own.
            ang = self._scoring_for(model)(ang)
            # Exposure for the whole group at once, into the model's per-worker count matrix.
            em = gw[0].exposure_model
            if em is not None and em.specs:
                slots, valid = em.classify(ang)
                gw[0].store.add(np.fromiter((w.row for w in gw), dtype=np.int64, count=len(gw)), slots, valid)
            # Stages: one vectorised call per stage for the whole group, as in the batch path.
            for stage in self.score_stages:
                stage(gw, gf, ang, model.angle_names)
        st = self.stats
        max_spans = self.config.max_gap_spans
        for w, f in ready:
            w.frames += 1
            if f.arrival_time_s > w.last_arrival_s:
                w.last_arrival_s = f.arrival_time_s
            if not f.all_valid:
                w.segment_invalid += ~f.valid
                w.track_sensor_gaps(f, max_spans)
            elif w.sensor_gaps_open:
                w.track_sensor_gaps(f, max_spans)
            if f.late:
                w.frames_late += 1
                st.frames_late += 1
            elif w.last is None or f.counter >= w.last.counter:
                w.last = f
            if w.capture is not None and not f.late and len(w.capture) < MAX_CAPTURE_FRAMES:
                w.capture.append(f)
        st.frames += len(ready)
        now = self.clock()
        out = []
        for _, f in ready:
            f.done_time_s = now
            out.append(f)
        if not self.defer_background:
            self.run_background()
        return out

    def run_background(self) -> None:
        """Work of the stages that is not part of any frame's scores (the running OCRA
        updates): run after each flush, or by the service once the tick is delivered."""
        for st in self._background:
            st.run_due()

    def push(self, pkt: SensorPacket) -> list[FrameResult]:
        """:meth:`ingest` then :meth:`flush` (one packet at a time; tests and replays)."""
        self.ingest(pkt)
        return self.flush()

    # -- reports -----------------------------------------------------------------------------------
    def snapshot(self, worker: str) -> dict[str, Any]:
        """JSON-ready state of one worker: current angles, exposure, coverage, scores."""
        w = self.workers[worker]
        f = w.last
        exp = w.exposure()
        names = w.model.angle_names if w.model is not None else self.angle_names
        out: dict[str, Any] = {
            "worker": w.name,
            "calibrated": w.model is not None,
            "rate_hz": w.rate_hz,
            "segments": list(self.segments),
            "heading": w.heading_spec.method if w.heading_spec is not None else None,
            "coverage": w.coverage(),
            "exposure": exp.to_dict() if exp is not None else {},
            "scores": dict(w.scores_running),
            "ocra": w.ocra,
        }
        if f is not None:
            out["frame"] = {
                "counter": f.counter,
                "sample_time_s": f.sample_time_s,
                "valid": [bool(x) for x in f.valid],
                "angles_deg": ({n: finite_or_none(np.degrees(a)) for n, a in zip(names, f.angles_rad)}
                               if f.angles_rad is not None else {}),
                "positions_m": ([[finite_or_none(x) for x in p] for p in f.positions_m]
                                if f.positions_m is not None else []),
                "scores": {k: finite_or_none(v) for k, v in f.scores.items()},
            }
        return jsonable(out)


class _Gap:
    """A lost frame fed to a heading stream: no raw samples."""

    acc_TRF = gyr_TRF = mag_TRF = None


_GAP = _Gap()
