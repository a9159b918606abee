"""The live pipeline: packets of many workers in, per-frame kinematics, exposure and scores out.

Per worker and per frame, in this order:

1. **Validation.** A quaternion row that is NaN or whose norm is further than
   ``unit_tolerance`` from 1 becomes a gap (NaN) — it is flagged and counted, never
   turned into a number. Valid rows are renormalised, as the batch readers do.
2. **Ordering by counter.** Duplicates (a counter already processed) are dropped; a
   jump in the counter opens a *missing span*; a late packet that falls in a missing
   span is still processed (it fills its span in the exposure totals) but does not
   move the "current" state or the warning timers. Packets of single sensors are
   assembled into frames by counter.
3. **Calibration and kinematics**: :func:`ergocap.kinematics.solve`, the batch kernel.
   Frames of all workers ready in the same event-loop tick go through it together
   (one vectorised call per calibration), which is what keeps 50 suits at 100 Hz cheap.
4. **Running exposure**: frames spent in each posture zone (thresholds from the
   :class:`PipelineConfig`), with the frames each angle could *not* cover (a gap, a lost
   frame), and scores from the ergonomics stages when they are present.

The pipeline knows nothing of sockets or HTTP; :mod:`ergocap.live.service` drives it.
Its batch twin for the parity test is :func:`exposure_batch` over
:func:`ergocap.kinematics.compute_kinematics`.
"""

from __future__ import annotations

import fnmatch
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from ..body.model import SEGMENTS, BodyModel
from ..calibration.artifact import BodyCalibration, SegmentCalibration
from ..io.files import read_mapping_file
from ..io.recording import InputError, Recording
from ..io.suit import Suit
from ..kinematics.motion import KinematicsModel, build_model, solve
from .types import SensorPacket

__all__ = [
    "ZoneSpec",
    "PipelineConfig",
    "DEFAULT_ZONES",
    "ExposureModel",
    "Exposure",
    "exposure_batch",
    "FrameResult",
    "WorkerState",
    "LivePipeline",
    "PipelineStats",
    "identity_calibration",
    "skeleton_bones",
    "recording_packets",
    "json_safe",
    "CalibrationStep",
    "CalibrationSession",
    "default_calibration_steps",
    "calibration_quality",
    "IndexScoreStage",
    "default_score_stages",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ZoneSpec:
    """Posture zones of one joint angle.

    Attributes
    ----------
    angle : str
        Angle name without unit (``"right_shoulder_flexion"``).
    bounds_deg : tuple of float
        Increasing zone boundaries; ``len(bounds_deg) + 1`` zones. A value equal to a
        bound belongs to the zone above it (``value >= bound``).
    absolute : bool
        Zone the magnitude ``|angle|`` (wrist flexion/extension, trunk bending both ways).
    """

    angle: str
    bounds_deg: tuple[float, ...]
    absolute: bool = False

    def labels(self) -> list[str]:
        """Human-readable zone names, e.g. ``["<20", "20-60", ">=60"]``."""
        b = [f"{x:g}" for x in self.bounds_deg]
        pre = "|a|" if self.absolute else ""
        if not b:
            return ["all"]
        return [f"{pre}<{b[0]}"] + [f"{b[i]}-{b[i + 1]}" for i in range(len(b) - 1)] + [f"{pre}>={b[-1]}"]


#: Default zones, loosely after the posture classes of OCRA / RULA (degrees). Angles a
#: suit does not compute are ignored.
DEFAULT_ZONES: tuple[ZoneSpec, ...] = (
    *(ZoneSpec(f"{s}_shoulder_flexion", (20.0, 45.0, 90.0)) for s in ("right", "left")),
    *(ZoneSpec(f"{s}_shoulder_abduction", (20.0, 45.0, 90.0)) for s in ("right", "left")),
    *(ZoneSpec(f"{s}_elbow_flexion", (60.0, 100.0)) for s in ("right", "left")),
    *(ZoneSpec(f"{s}_wrist_flexion", (15.0, 45.0), absolute=True) for s in ("right", "left")),
    *(ZoneSpec(f"{s}_wrist_deviation", (10.0, 20.0), absolute=True) for s in ("right", "left")),
    ZoneSpec("trunk_flexion", (0.0, 20.0, 60.0)),
    ZoneSpec("neck_flexion", (10.0, 20.0)),
    *(ZoneSpec(f"{s}_knee_flexion", (30.0, 60.0)) for s in ("right", "left")),
)


@dataclass
class PipelineConfig:
    """Settings of the live pipeline (loaded from TOML/JSON, or built in code).

    Attributes
    ----------
    rate_hz : float or None
        Nominal frame rate; ``None`` takes the source's, else estimates it from the
        first frames' counters and time stamps.
    zones : tuple of ZoneSpec
    unit_tolerance : float
        Largest accepted ``| |q| - 1 |``; larger is a gap (``ergocap.io`` uses 1e-2 too).
    assembly_frames : int
        Per-sensor packets: a frame still missing sensors is completed (with gaps) once a
        counter this many frames newer has arrived.
    late_frames : int
        How far behind the newest counter a late frame is still accepted; older ones
        are counted as ``late_dropped``.
    reset_frames : int
        A counter this far *behind* the newest is a sender restart (or wrap), not a
        late packet: the worker's counter base restarts.
    max_gap_spans : int
        Gap spans kept per worker for the report (the totals are always complete).
    multi_sensor_packets_are_frames : bool
        A packet with two or more sensors is a whole suit frame: sensors it lacks are
        gaps at once (a sensor that stopped), instead of waiting ``assembly_frames``.
        Single-sensor packets are always assembled by counter.
    loads : dict or None
        The ``[loads]`` table (:class:`~ergocap.live.stages.LoadsSettings`): an F/T stream
        and what the joint-moment stage needs; None: no loads stage.
    ocra : dict
        The ``[ocra]`` table: ``chunk_frames``, ``tables_version``, ``interpolation``
        (:class:`~ergocap.live.stages.OcraStage`).
    """

    rate_hz: float | None = None
    zones: tuple[ZoneSpec, ...] = DEFAULT_ZONES
    unit_tolerance: float = 1e-2
    assembly_frames: int = 2
    late_frames: int = 200
    reset_frames: int = 2000
    max_gap_spans: int = 1000
    multi_sensor_packets_are_frames: bool = True
    loads: dict[str, Any] | None = None
    ocra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "pipeline config") -> "PipelineConfig":
        """Build from ``{"rate_hz": …, "zones": [{"angle": …, "bounds_deg": […], "absolute": …}]}``."""
        known = {"rate_hz", "zones", "unit_tolerance", "assembly_frames", "late_frames", "reset_frames", "max_gap_spans",
                 "multi_sensor_packets_are_frames", "loads", "ocra"}
        extra = set(data) - known - {"rule", "rules", "alerts"}
        if extra:
            raise InputError(f"{where}: unknown keys {sorted(extra)}; expected {sorted(known)}")
        kw: dict[str, Any] = {k: data[k] for k in known - {"zones"} if k in data}
        for k in ("loads", "ocra"):
            if k in data and not isinstance(data[k], Mapping):
                raise InputError(f"{where}: [{k}] must be a table")
        if "zones" in data:
            zs = []
            for i, z in enumerate(data["zones"]):
                try:
                    b = tuple(float(x) for x in z["bounds_deg"])
                    zs.append(ZoneSpec(str(z["angle"]), b, bool(z.get("absolute", False))))
                except (KeyError, TypeError, ValueError) as e:
                    raise InputError(f"{where}: zones[{i}]: expected angle and bounds_deg (list of degrees): {e}") from None
                if any(b[j + 1] <= b[j] for j in range(len(b) - 1)):
                    raise InputError(f"{where}: zones[{i}] ({z['angle']}): bounds_deg must increase")
            kw["zones"] = tuple(zs)
        return cls(**kw)

    @classmethod
    def load(cls, path: str | Path) -> "PipelineConfig":
        """Read a TOML or JSON file (the same file may also hold the alert rules)."""
        return cls.from_dict(_load_mapping(path), where=str(path))


def _load_mapping(path: str | Path) -> dict[str, Any]:
    return read_mapping_file(path, "config file")


# --------------------------------------------------------------------------------------
# Exposure: one model, a streaming accumulator and its batch twin.


@dataclass(frozen=True)
class ExposureModel:
    """Zones bound to the angle order of a kinematics model.

    Attributes
    ----------
    specs : tuple of ZoneSpec
        The specs whose angle the model computes.
    cols : numpy.ndarray of int, shape (A,)
        Column of each spec's angle in ``angles_rad``.
    offsets : numpy.ndarray of int, shape (A,)
        First slot of each spec in the flat zone array.
    n_slots : int
    """

    specs: tuple[ZoneSpec, ...]
    cols: NDArray[np.int64]
    offsets: NDArray[np.int64]
    n_slots: int
    _bounds: Array = field(repr=False, default=None)  # (A, Bmax) rad, padded with +inf
    _abs: NDArray[np.bool_] = field(repr=False, default=None)

    @classmethod
    def build(cls, specs: Iterable[ZoneSpec], angle_names: Sequence[str]) -> "ExposureModel":
        """Keep the specs whose angle is in ``angle_names``."""
        names = list(angle_names)
        kept = [z for z in specs if z.angle in names]
        nb = max((len(z.bounds_deg) for z in kept), default=0)
        bounds = np.full((len(kept), max(nb, 1)), np.inf)
        for i, z in enumerate(kept):
            bounds[i, : len(z.bounds_deg)] = np.radians(z.bounds_deg)
        sizes = [len(z.bounds_deg) + 1 for z in kept]
        offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int) if kept else np.zeros(0, dtype=int)
        return cls(
            specs=tuple(kept),
            cols=np.array([names.index(z.angle) for z in kept], dtype=int),
            offsets=offsets,
            n_slots=int(sum(sizes)),
            _bounds=bounds,
            _abs=np.array([z.absolute for z in kept], dtype=bool),
        )

    def classify(self, angles_rad: Array) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Zone slot of each spec for ``(N, D)`` angles: ``(slots (N, A), valid (N, A))``."""
        a = angles_rad[:, self.cols]
        a = np.where(self._abs, np.abs(a), a)
        valid = np.isfinite(a)
        with np.errstate(invalid="ignore"):
            z = (a[..., None] >= self._bounds).sum(axis=-1)
        return self.offsets + z, valid


@dataclass
class Exposure:
    """Frames in each posture zone, and the frames that could not be classified.

    Attributes
    ----------
    specs : tuple of ZoneSpec
    zone_frames : numpy.ndarray of int, shape (n_slots,)
        Frames in each zone, specs one after the other (``ExposureModel.offsets``).
    covered_frames : numpy.ndarray of int, shape (A,)
        Frames in which the angle had a value.
    uncovered_frames : numpy.ndarray of int, shape (A,)
        Frames in which it had none: a sensor gap, an invalid quaternion, a lost frame.
    rate_hz : float
    """

    specs: tuple[ZoneSpec, ...]
    zone_frames: NDArray[np.int64]
    covered_frames: NDArray[np.int64]
    uncovered_frames: NDArray[np.int64]
    rate_hz: float

    def to_dict(self) -> dict[str, Any]:
        """Seconds per zone and coverage per angle, JSON-ready."""
        out: dict[str, Any] = {}
        off = 0
        dt = 1.0 / self.rate_hz if self.rate_hz else float("nan")
        for i, z in enumerate(self.specs):
            n = len(z.bounds_deg) + 1
            cov, unc = int(self.covered_frames[i]), int(self.uncovered_frames[i])
            out[z.angle] = {
                "bounds_deg": list(z.bounds_deg),
                "absolute": z.absolute,
                "zones": z.labels(),
                "time_s": [float(x) * dt for x in self.zone_frames[off : off + n]],
                "covered_s": cov * dt,
                "uncovered_s": unc * dt,
                "coverage": cov / (cov + unc) if cov + unc else 0.0,
            }
            off += n
        return out


def exposure_batch(angles_rad: Array, angle_names: Sequence[str], config: PipelineConfig, rate_hz: float) -> Exposure:
    """Posture exposure of a whole take (the batch twin of the live accumulator).

    Parameters
    ----------
    angles_rad : numpy.ndarray, shape (N, D)
        E.g. ``compute_kinematics(...).angles_rad``; NaN where not covered.
    angle_names : sequence of str
    config : PipelineConfig
    rate_hz : float

    Returns
    -------
    Exposure
    """
    m = ExposureModel.build(config.zones, angle_names)
    slots, valid = m.classify(np.asarray(angles_rad, dtype=float))
    zf = np.bincount(slots[valid], minlength=m.n_slots).astype(np.int64)
    cov = valid.sum(axis=0).astype(np.int64)
    return Exposure(m.specs, zf, cov, len(angles_rad) - cov, float(rate_hz))


class _ExposureStore:
    """Zone, covered and uncovered frame counts of every worker of one exposure model, one row each.

    One matrix per model lets :meth:`LivePipeline.flush` add a whole tick's frames with
    three ``bincount`` calls, whatever the number of workers, instead of three array
    operations per frame. Rows are never reused (a recalibrated worker takes a new one).
    """

    __slots__ = ("zone", "cov", "unc", "rows")

    def __init__(self, n_slots: int, n_specs: int, capacity: int = 16) -> None:
        self.zone = np.zeros((capacity, n_slots), dtype=np.int64)
        self.cov = np.zeros((capacity, n_specs), dtype=np.int64)
        self.unc = np.zeros((capacity, n_specs), dtype=np.int64)
        self.rows = 0

    def new_row(self) -> int:
        if self.rows == self.zone.shape[0]:  # grow by doubling; workers read their row by index
            self.zone = np.concatenate([self.zone, np.zeros_like(self.zone)])
            self.cov = np.concatenate([self.cov, np.zeros_like(self.cov)])
            self.unc = np.concatenate([self.unc, np.zeros_like(self.unc)])
        self.rows += 1
        return self.rows - 1

    def add(self, rows: NDArray[np.int64], slots: NDArray[np.int64], valid: NDArray[np.bool_]) -> None:
        """Count ``(B, A)`` zone slots of frames of the workers in ``rows (B,)``."""
        cap, ns = self.zone.shape
        na = self.cov.shape[1]
        r = rows[:, None]
        if valid.all():
            self.zone += np.bincount((r * ns + slots).ravel(), minlength=cap * ns).reshape(cap, ns)
            self.cov += np.bincount(rows, minlength=cap)[:, None]
            return
        self.zone += np.bincount((r * ns + slots)[valid], minlength=cap * ns).reshape(cap, ns)
        flat = r * na + np.arange(na)
        self.cov += np.bincount(flat[valid], minlength=cap * na).reshape(cap, na)
        self.unc += np.bincount(flat[~valid], minlength=cap * na).reshape(cap, na)


_EMPTY_STORE = _ExposureStore(0, 0, capacity=1)  # workers without a calibration: nothing to count


# --------------------------------------------------------------------------------------
# Per-worker state.


@dataclass(slots=True)
class FrameResult:
    """One processed frame of one worker.

    Attributes
    ----------
    worker : str
    counter : int
        Frame counter in the worker's epoch (sender's counter, or derived from time).
    sample_time_s, arrival_time_s, done_time_s : float
        Sender time stamp; ``time.monotonic()`` of the (last) packet's arrival and at the
        end of processing (the latency is their difference).
    q_VCS_BCS : numpy.ndarray (K, 4) or None
        None while the worker has no calibration.
    angles_rad : numpy.ndarray (D,) or None
    positions_m : numpy.ndarray (P, 3) or None
    valid : numpy.ndarray of bool, shape (K,)
        Segments whose quaternion passed validation.
    late : bool
        A late frame (filled a missing span): counted in the exposure, not "current".
    all_valid : bool
        ``valid.all()``, computed once (the per-frame bookkeeping reads it).
    scores : dict
        Per-frame scores from the ergonomics stages (empty without them).
    gyr_TRF : numpy.ndarray (K, 3) or None
        Gyroscope samples in segment order, when the packet had them (the loads stage
        rotates them into each BCS, as the batch path does).
    torques_Nm : numpy.ndarray (J,) or None
        Joint moments from the loads stage (``LoadsStage.names`` order).
    """

    worker: str
    counter: int
    sample_time_s: float
    arrival_time_s: float
    valid: NDArray[np.bool_]
    q_ECS_TRF: Array
    late: bool = False
    all_valid: bool = True
    done_time_s: float = 0.0
    q_VCS_BCS: Array | None = None
    angles_rad: Array | None = None
    positions_m: Array | None = None
    scores: dict[str, float] = field(default_factory=dict)
    gyr_TRF: Array | None = None
    torques_Nm: Array | None = None


@dataclass
class PipelineStats:
    """Counters of the pipeline (exported on ``/metrics``)."""

    packets: int = 0
    frames: int = 0
    frames_late: int = 0
    frames_lost: int = 0
    dropped_duplicate: int = 0
    dropped_late: int = 0
    dropped_malformed: int = 0
    dropped_unknown_sensor: int = 0
    quat_nan: int = 0
    quat_nonunit: int = 0
    counter_resets: int = 0

    @property
    def frames_dropped(self) -> int:
        """Frames received but not processed (duplicates, too late, malformed)."""
        return self.dropped_duplicate + self.dropped_late + self.dropped_malformed


class _Partial:
    """A frame being assembled from per-sensor packets."""

    __slots__ = ("q", "filled", "sample_time_s", "arrival_time_s", "late")

    def __init__(self, k: int, late: bool) -> None:
        self.q = np.full((k, 4), np.nan)
        self.filled = np.zeros(k, dtype=bool)
        self.sample_time_s = 0.0
        self.arrival_time_s = 0.0
        self.late = late


class WorkerState:
    """Everything the pipeline keeps for one worker: ordering, coverage, exposure.

    Not constructed directly: :meth:`LivePipeline.worker` creates it on the first packet.
    """

    def __init__(self, name: str, pipeline: "LivePipeline") -> None:
        self.name = name
        self.pipeline = pipeline
        self.segments = pipeline.segments
        k = len(self.segments)
        self.calibration: BodyCalibration | None = pipeline.calibration
        self.model: KinematicsModel | None = pipeline._model_for(self.calibration)
        self.exposure_model: ExposureModel | None = pipeline._exposure_for(self.model)
        self.rate_hz: float | None = pipeline.config.rate_hz
        self._t_first: tuple[int, float] | None = None
        # Counter bookkeeping: base of the epoch, newest counter, missing spans [a, b).
        self.c_first: int | None = None
        self.c_max: int | None = None
        self.missing: list[list[int]] = []
        self.gap_spans: list[dict[str, Any]] = []  # closed lost-frame spans (counters and times)
        self.sensor_gaps: list[dict[str, Any]] = []  # per-segment runs of invalid/absent samples
        self._sensor_gap_open: dict[int, dict[str, Any]] = {}
        self.partials: dict[int, _Partial] = {}
        self.frames = 0
        self.frames_late = 0
        self.frames_lost = 0
        self.lost_base = 0
        self.segment_invalid = np.zeros(k, dtype=np.int64)
        self.last: FrameResult | None = None
        self.last_arrival_s = -math.inf  # arrival of the newest processed frame (activity)
        self.capture: list[FrameResult] | None = None  # live calibration window
        self._reset_exposure()
        self.score_state: dict[str, Any] = {}
        self.scores_running: dict[str, float] = {}
        self.ocra: dict[str, Any] = {}  # running OCRA figures per limb (OcraStage)

    # -- exposure ----------------------------------------------------------------------
    def _reset_exposure(self) -> None:
        m = self.exposure_model
        if m is None:
            self._store, self._row = _EMPTY_STORE, 0
        else:
            self._store = self.pipeline._exposure_store(m)
            self._row = self._store.new_row()

    @property
    def zone_frames(self) -> NDArray[np.int64]:
        """Frames in each zone so far (a view of the worker's row)."""
        return self._store.zone[self._row]

    @property
    def covered_frames(self) -> NDArray[np.int64]:
        """Frames in which each zoned angle had a value."""
        return self._store.cov[self._row]

    @property
    def uncovered_frames(self) -> NDArray[np.int64]:
        """Processed frames in which each zoned angle had none (lost frames not included)."""
        return self._store.unc[self._row]

    def exposure(self) -> Exposure | None:
        """Running exposure (lost frames count as uncovered for every angle)."""
        if self.exposure_model is None:
            return None
        unc = self.uncovered_frames + max(0, self.frames_lost - self.lost_base)
        return Exposure(self.exposure_model.specs, self.zone_frames.copy(), self.covered_frames.copy(),
                        unc, self.rate_hz or float("nan"))

    # -- calibration ---------------------------------------------------------------------
    def set_calibration(self, calibration: BodyCalibration | None) -> None:
        """Use a new calibration from the next frame on; exposure restarts (new zero)."""
        self.calibration = calibration
        self.model = self.pipeline._model_for(calibration)
        self.exposure_model = self.pipeline._exposure_for(self.model)
        self._reset_exposure()
        self.lost_base = self.frames_lost
        self.score_state = {}
        self.scores_running = {}
        self.ocra = {}

    # -- times -----------------------------------------------------------------------------
    def _observe_rate(self, counter: int, t: float) -> None:
        if self.rate_hz is not None:
            return
        if self._t_first is None:
            self._t_first = (counter, t)
            return
        dc, dt = counter - self._t_first[0], t - self._t_first[1]
        if dc >= 5 and dt > 0:
            self.rate_hz = dc / dt

    def time_of(self, counter: int) -> float:
        """Sender time of a counter (from the first frame and the rate)."""
        if self._t_first is None or not self.rate_hz:
            return float("nan")
        return self._t_first[1] + (counter - self._t_first[0]) / self.rate_hz

    def coverage(self) -> dict[str, Any]:
        """What the running figures could not cover: lost-frame spans and sensor gaps."""
        open_missing = [
            {"from_counter": a, "to_counter": b, "start_s": self.time_of(a), "stop_s": self.time_of(b), "frames": b - a,
             "may_arrive_late": True}
            for a, b in self.missing
        ]
        sg = list(self.sensor_gaps) + [dict(v, open=True) for v in self._sensor_gap_open.values()]
        total = self.frames + self.frames_lost
        return {
            "frames": self.frames,
            "frames_late": self.frames_late,
            "frames_lost": self.frames_lost,
            "frame_coverage": self.frames / total if total else 0.0,
            "lost_spans": self.gap_spans + open_missing,
            "sensor_gaps": sg,
            "segment_invalid_frames": {s: int(n) for s, n in zip(self.segments, self.segment_invalid) if n},
        }


def identity_calibration(segments: Sequence[str]) -> BodyCalibration:
    """The calibration of segment-level streams (MVN): orientations are already of the BCS."""
    ident = np.array([1.0, 0.0, 0.0, 0.0])
    return BodyCalibration(ident.copy(), {s: SegmentCalibration(ident.copy(), "sender") for s in segments},
                           vcs={"from": "sender (segment-level stream)"})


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


#: A score stage: ``(workers, frames, angles (B, D), angle names)``, one entry per frame of a
#: batch (a worker may appear several times, in counter order); it fills ``FrameResult.scores``
#: and the workers' ``scores_running``.
ScoreStage = Callable[[Sequence[WorkerState], Sequence[FrameResult], Array, Sequence[str]], None]


def _validate_quats(q: Array, tol: float) -> tuple[Array, Any, Any]:
    """Renormalise quaternion rows ``(..., 4)``; a NaN row or one whose norm is further than
    ``tol`` from 1 becomes NaN (a gap). Returns ``(q, NaN rows, non-unit rows)`` counted
    over the last-but-one axis, or ``(q, None, None)`` when every row is good.

    The norm is written out component by component so that one packet and a burst of
    packets give bit-identical results (no reduction whose order depends on the shape).
    """
    qq = q * q
    n = np.sqrt(qq[..., 0] + qq[..., 1] + qq[..., 2] + qq[..., 3])
    good = np.abs(n - 1.0) <= tol  # False for NaN too
    if good.all():
        return q / n[..., None], None, None
    finite = np.isfinite(n)
    return (q / np.where(good, n, np.nan)[..., None], (~finite).sum(axis=-1), (finite & ~good).sum(axis=-1))


class LivePipeline:
    """The per-frame pipeline for every worker of a service.

    Parameters
    ----------
    suit : Suit
        Segments and sensor ids (ids or globs; ``sensor_segments`` overrides).
    body : BodyModel
    calibration : BodyCalibration or None
        Shared starting calibration; None means "calibrate live" (frames are validated,
        counted and recorded, and produce no angles until a calibration is set).
    config : PipelineConfig, optional
    sensor_segments : mapping of str to str, optional
        Sensor id → segment, when the suit's patterns are file-name globs (replay of a
        per-sensor export) or the source knows better.
    score_stages : sequence of ScoreStage, optional
        Per-frame score stages (:func:`default_score_stages`: RULA, REBA when the
        ergonomics package has them); each fills ``FrameResult.scores`` and
        ``WorkerState.scores_running``.
    clock : callable
        ``time.monotonic`` (replaced in tests).
    """

    def __init__(
        self,
        suit: Suit,
        body: BodyModel,
        calibration: BodyCalibration | None = None,
        config: PipelineConfig | None = None,
        sensor_segments: Mapping[str, str] | None = None,
        score_stages: Sequence[ScoreStage] = (),
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.suit = suit
        self.body = body
        self.config = config or PipelineConfig()
        self.segments: tuple[str, ...] = body.segments
        self.calibration = calibration
        self.stats = PipelineStats()
        self.workers: dict[str, WorkerState] = {}
        self.score_stages = list(score_stages)
        self._background = [st for st in self.score_stages if hasattr(st, "run_due")]
        #: True: :meth:`flush` leaves :meth:`run_background` to the caller (the service).
        self.defer_background = False
        self.clock = clock
        self._sensor_segments = dict(sensor_segments or {})
        self._sensor_cache: dict[str, int | None] = {}
        self._models: dict[int, tuple[BodyCalibration, KinematicsModel]] = {}
        self._exposures: dict[int, ExposureModel] = {}
        self._stores: dict[int, tuple[ExposureModel, _ExposureStore]] = {}
        self._ready: list[tuple[WorkerState, FrameResult]] = []
        self._ident = identity_calibration(self.segments)
        self._seg_index = {s: i for i, s in enumerate(self.segments)}
        self._row_cache: dict[tuple[str, ...], tuple[NDArray[np.int64], NDArray[np.int64], int]] = {}
        probe = self._model_for(self._ident)
        self.angle_names: tuple[str, ...] = probe.angle_names
        self.point_names: tuple[str, ...] = probe.point_names
        self.bones = skeleton_bones(body, self.point_names)

    # -- models ----------------------------------------------------------------------------
    def _model_for(self, calibration: BodyCalibration | None) -> KinematicsModel | None:
        if calibration is None:
            return None
        # Keyed by identity, the calibration kept alive with its model so that the id is
        # never reused: workers sharing one calibration share one model, hence one batch.
        hit = self._models.get(id(calibration))
        if hit is None:
            hit = (calibration, build_model(self.body, calibration))
            self._models[id(calibration)] = hit
        return hit[1]

    def _exposure_for(self, model: KinematicsModel | None) -> ExposureModel | None:
        if model is None:
            return None
        key = id(model)
        e = self._exposures.get(key)
        if e is None:
            e = ExposureModel.build(self.config.zones, model.angle_names)
            self._exposures[key] = e
        return e

    def _exposure_store(self, em: ExposureModel) -> _ExposureStore:
        hit = self._stores.get(id(em))
        if hit is None:
            hit = (em, _ExposureStore(em.n_slots, len(em.specs)))
            self._stores[id(em)] = hit
        return hit[1]

    def worker(self, name: str) -> WorkerState:
        """The state of a worker, created on first use."""
        w = self.workers.get(name)
        if w is None:
            w = WorkerState(name, self)
            self.workers[name] = w
        return w

    def set_calibration(self, worker: str, calibration: BodyCalibration) -> None:
        """Install a (live) calibration for one worker."""
        self.worker(worker).set_calibration(calibration)

    # -- sensor mapping ----------------------------------------------------------------------
    def _segment_of(self, sensor: str) -> int | None:
        try:
            return self._sensor_cache[sensor]
        except KeyError:
            pass
        seg = self._sensor_segments.get(sensor)
        if seg is None:
            if sensor in self._seg_index:  # segment-level streams and simulated suits name segments
                seg = sensor
            else:
                for s, pat in self.suit.segments.items():
                    if sensor == pat or fnmatch.fnmatchcase(sensor, pat):
                        seg = s
                        break
        out = self._seg_index.get(seg) if seg is not None else None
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

    # -- ingest --------------------------------------------------------------------------------
    def ingest(self, pkt: SensorPacket) -> None:
        """Validate one packet and queue the frames it completes (see :meth:`flush`).

        Never raises on bad data: malformed packets, unknown sensors and invalid
        quaternions are counted in :attr:`stats`.
        """
        self._ingest(pkt, None)

    def ingest_many(self, packets: Sequence[SensorPacket], quat: Array | None = None) -> None:
        """:meth:`ingest` for a burst of packets, validating their quaternions in one pass.

        The result is that of ingesting them one by one, in order. Whole-suit packets that
        share one sensor tuple (every MVN or simulated suit datagram of a tick) are
        validated and reordered with a handful of array operations for the whole burst;
        anything else goes packet by packet.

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
                if all((p.sensors is s0 or p.sensors == s0) and p.gyr is None for p in packets):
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
        qs, bad_nan, bad_nonunit = _validate_quats(qs, self.config.unit_tolerance)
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
        except (TypeError, ValueError, AttributeError):
            st.dropped_malformed += 1
            return
        rows, segs, unknown, whole = self._rows(sensors)
        if unknown:
            st.dropped_unknown_sensor += unknown
        if rows.size == 0:
            return
        w = self.workers.get(w_name)
        if w is None:
            w = self.worker(w_name)
            if pkt.segment_level:
                # Segment-level streams (MVN) are calibrated by the sender: no sensor-to-segment step.
                w.set_calibration(self._ident)
        if counter_in is None:
            # No sender counter: derive one from the time stamp (needs a rate).
            if w.rate_hz is None:
                w.rate_hz = self.config.rate_hz or 100.0
            counter = int(round(t * w.rate_hz))
        else:
            counter = int(counter_in)
        # Ordering by counter first: duplicates and too-late packets go before any work.
        if w.c_max is None:
            w.c_first = w.c_max = counter - 1  # so that the first frame is "new" and opens no span
            state = "new"
        elif counter > w.c_max:
            state = "new"
        elif counter in w.partials:
            state = "partial"
        elif counter < w.c_max - self.config.reset_frames:
            self._restart(w, counter)
            state = "new"
        elif self._in_missing(w, counter):
            if counter < w.c_max - self.config.late_frames:
                st.dropped_late += 1
                return
            state = "late"
        else:
            st.dropped_duplicate += 1
            return
        # Validation is counted for accepted packets only: a duplicate is not counted twice.
        if pre is None:
            qs, bn, bu = _validate_quats(q[rows] if rows.size != len(sensors) else q, self.config.unit_tolerance)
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
            w._observe_rate(counter, t)
        if whole is not None and state != "partial":
            self._enter(w, counter, state)
            if fq is None:
                if whole.size == len(self.segments):
                    fq = qs[whole]
                else:
                    fq = np.full((len(self.segments), 4), np.nan)
                    fq[whole] = qs
                self._queue(w, counter, t, arrival, fq, state == "late")
                g = pkt.gyr
                if g is not None:
                    g = np.asarray(g, dtype=float)
                    if g.shape == (len(sensors), 3):  # the same row mapping as the quaternions
                        gk = g[rows] if rows.size != len(sensors) else g
                        if whole.size == len(self.segments):
                            gg = gk[whole]
                        else:
                            gg = np.full((len(self.segments), 3), np.nan)
                            gg[whole] = gk
                        self._ready[-1][1].gyr_TRF = gg
            else:
                self._ready.append((w, FrameResult(w.name, counter, t, arrival, valid, fq, state == "late", all_valid)))
        else:
            if fq is not None:
                qs = fq[segs]  # back to packet-row order (fq[segs[i]] is row i)
            p = w.partials.get(counter)
            if p is None:
                p = _Partial(len(self.segments), state == "late")
                w.partials[counter] = p
                self._enter(w, counter, state)
            elif p.filled[segs].all():
                st.dropped_duplicate += 1
                return
            p.q[segs] = qs
            p.filled[segs] = True
            p.sample_time_s = t
            p.arrival_time_s = max(p.arrival_time_s, arrival)
            if p.filled.all():
                del w.partials[counter]
                self._queue(w, counter, t, p.arrival_time_s, p.q, p.late)
        if w.partials:
            self._expire_partials(w, w.c_max)

    def _enter(self, w: WorkerState, counter: int, state: str) -> None:
        if state == "new":
            self._advance(w, counter)
        elif state == "late":
            self._fill_missing(w, counter)

    def _queue(self, w: WorkerState, counter: int, t: float, arrival: float, q: Array, late: bool) -> None:
        valid = np.isfinite(q[:, 0])
        self._ready.append((w, FrameResult(w.name, counter, t, arrival, valid, q, late, bool(valid.all()))))

    def _advance(self, w: WorkerState, counter: int) -> None:
        """A new newest counter: the frames skipped over become a missing span."""
        if counter > w.c_max + 1:
            w.missing.append([w.c_max + 1, counter])
            w.frames_lost += counter - w.c_max - 1
            self.stats.frames_lost += counter - w.c_max - 1
        w.c_max = counter
        # Spans too old to be filled by a late frame become final gap spans.
        lim = counter - self.config.late_frames
        while w.missing and w.missing[0][1] <= lim:
            a, b = w.missing.pop(0)
            if len(w.gap_spans) < self.config.max_gap_spans:
                w.gap_spans.append({"from_counter": a, "to_counter": b, "start_s": w.time_of(a),
                                    "stop_s": w.time_of(b), "frames": b - a})

    @staticmethod
    def _in_missing(w: WorkerState, c: int) -> bool:
        return any(a <= c < b for a, b in w.missing)

    def _fill_missing(self, w: WorkerState, c: int) -> None:
        for i, (a, b) in enumerate(w.missing):
            if a <= c < b:
                parts = [[a, c]] if c > a else []
                if c + 1 < b:
                    parts.append([c + 1, b])
                w.missing[i : i + 1] = parts
                w.frames_lost -= 1
                self.stats.frames_lost -= 1
                return

    def _expire_partials(self, w: WorkerState, newest: int) -> None:
        """Complete frames still waiting for sensors once newer counters have arrived."""
        lim = newest - self.config.assembly_frames
        for c in [c for c in w.partials if c <= lim]:
            p = w.partials.pop(c)
            self._queue(w, c, p.sample_time_s, p.arrival_time_s, p.q, p.late)

    def _restart(self, w: WorkerState, counter: int) -> None:
        """The sender restarted (or its counter wrapped): a new epoch; old spans are closed."""
        self.stats.counter_resets += 1
        for a, b in w.missing:
            if len(w.gap_spans) < self.config.max_gap_spans:
                w.gap_spans.append({"from_counter": a, "to_counter": b, "start_s": w.time_of(a),
                                    "stop_s": w.time_of(b), "frames": b - a})
        w.missing.clear()
        for c in sorted(w.partials):
            p = w.partials.pop(c)
            self._queue(w, c, p.sample_time_s, p.arrival_time_s, p.q, p.late)
        w.c_max = counter - 1
        w.c_first = counter
        if self.config.rate_hz is None:
            w._t_first = None

    def finish_stages(self) -> None:
        """Bring every stage's running figures up to the last processed frame (OCRA chunks)."""
        self.run_background()
        for st in self.score_stages:
            fin = getattr(st, "finish", None)
            if fin is not None:
                for w in self.workers.values():
                    fin(w)

    def drain(self) -> None:
        """End of stream: complete every frame still waiting for sensors."""
        for w in self.workers.values():
            for c in sorted(w.partials):
                p = w.partials.pop(c)
                self._queue(w, c, p.sample_time_s, p.arrival_time_s, p.q, late=False)

    # -- flush ------------------------------------------------------------------------------------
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

    def flush(self) -> list[FrameResult]:
        """Run kinematics, exposure and scores on every queued frame (batched per calibration).

        Returns
        -------
        list of FrameResult
            In arrival order.
        """
        ready, self._ready = self._ready, []
        if not ready:
            return []
        groups: dict[int, list[int]] = {}
        for i, (w, _) in enumerate(ready):
            if w.model is not None:
                groups.setdefault(id(w.model), []).append(i)
        for idxs in groups.values():
            model = ready[idxs[0]][0].model
            gw = [ready[i][0] for i in idxs]
            gf = [ready[i][1] for i in idxs]
            q = np.stack([f.q_ECS_TRF for f in gf]) if len(gf) > 1 else gf[0].q_ECS_TRF[None]
            qv, ang, pos = solve(model, q)
            for j, f in enumerate(gf):
                f.q_VCS_BCS, f.angles_rad, f.positions_m = qv[j], ang[j], pos[j]
            # Exposure for the whole group at once, into the model's per-worker count matrix.
            em = gw[0].exposure_model
            if em is not None and em.specs:
                slots, valid = em.classify(ang)
                store = gw[0]._store
                store.add(np.fromiter((w._row for w in gw), dtype=np.int64, count=len(gw)), slots, valid)
            # Scores: one vectorised call per stage for the whole group, as in the batch path.
            for stage in self.score_stages:
                stage(gw, gf, ang, model.angle_names)
        st = self.stats
        for w, f in ready:
            w.frames += 1
            if f.arrival_time_s > w.last_arrival_s:
                w.last_arrival_s = f.arrival_time_s
            if not f.all_valid:
                w.segment_invalid += ~f.valid
                self._track_sensor_gaps(w, f)
            elif w._sensor_gap_open:
                self._track_sensor_gaps(w, f)
            if f.late:
                w.frames_late += 1
                st.frames_late += 1
            elif w.last is None or f.counter >= w.last.counter:
                w.last = f
            if w.capture is not None and not f.late:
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

    def _track_sensor_gaps(self, w: WorkerState, f: FrameResult) -> None:
        if f.late:
            return
        bad = np.flatnonzero(~f.valid)
        opened = w._sensor_gap_open
        if not opened and bad.size == 0:
            return
        for k in bad:
            k = int(k)
            if k not in opened:
                opened[k] = {"segment": self.segments[k], "start_s": f.sample_time_s, "from_counter": f.counter}
        for k in [k for k in opened if f.valid[k]]:
            g = opened.pop(k)
            g.update(stop_s=f.sample_time_s, to_counter=f.counter, frames=f.counter - g["from_counter"])
            if len(w.sensor_gaps) < self.config.max_gap_spans:
                w.sensor_gaps.append(g)

    # -- reports ----------------------------------------------------------------------------------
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
                "angles_deg": ({n: _num(np.degrees(a)) for n, a in zip(names, f.angles_rad)}
                               if f.angles_rad is not None else {}),
                "positions_m": ([[_num(x) for x in p] for p in f.positions_m] if f.positions_m is not None else []),
                "scores": {k: _num(v) for k, v in f.scores.items()},
            }
        return json_safe(out)


def json_safe(obj: Any) -> Any:
    """A copy with every non-finite float (a gap, an unknown time) as None: JSON has no NaN."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        return json_safe(obj.item())
    return obj


def _num(x: float) -> float | None:
    """JSON has no NaN: a gap is null."""
    x = float(x)
    return x if math.isfinite(x) else None


def recording_packets(rec: Recording, worker: str = "w1", sensor_ids: Sequence[str] | None = None,
                      t0: float = 0.0) -> Iterable[SensorPacket]:
    """A :class:`Recording` as whole-suit packets (tests, parity, benchmarks).

    Parameters
    ----------
    rec : Recording
    worker : str
    sensor_ids : sequence of str, optional
        Ids to put in the packets (default the recording's).
    t0 : float
        Added to the arrival times (``arrival = t0 + time_s``).
    """
    ids = tuple(sensor_ids or rec.sensor_ids)
    for i in range(rec.n_samples):
        yield SensorPacket(worker, float(rec.time_s[i]), t0 + float(rec.time_s[i]), ids, rec.quat[i], counter=i,
                           acc=None if rec.acc is None else rec.acc[i], gyr=None if rec.gyr is None else rec.gyr[i])


# --------------------------------------------------------------------------------------
# Live calibration: record pose and movement windows, then the batch calibration.


@dataclass
class CalibrationStep:
    """One step of a live calibration.

    Attributes
    ----------
    name : str
        A static pose (``npose``, ``tpose``, ``cpose``) or a movement of
        :data:`ergocap.calibration.MOVEMENTS`.
    kind : {"static", "functional"}
    duration_s : float
        Suggested capture length (the dashboard counts it down).
    instructions : str
    """

    name: str
    kind: str
    duration_s: float
    instructions: str


_INSTRUCTIONS = {
    "npose": "Stand upright, arms hanging along the body, palms facing the thighs, thumbs forward. Hold still.",
    "tpose": "Stand upright, arms stretched out sideways at shoulder height, palms down. Hold still.",
    "cpose": "Stand upright, arms forward, palms pressed together in front of the chest. Hold still.",
    "elbow_flexion": "Arms along the body, thumbs forward: bend and straighten the elbows fully, about once a second.",
    "elbow_pronation": "Elbows bent at 90°: turn the palms up and down, about once a second.",
    "wrist_flexion": "Forearms still: bend the wrists so the palms move towards and away from the forearm.",
    "wrist_deviation": "Forearms still, palms down: tilt the hands side to side (thumb side, little-finger side).",
    "knee_flexion": "Holding on to something, swing each lower leg: bend and straighten the knee.",
    "ankle_flexion": "Seated, feet free: point the toes up and down.",
    "ankle_inversion": "Seated, feet free: turn the soles inwards and outwards.",
}


def default_calibration_steps(suit: Suit) -> list[CalibrationStep]:
    """N-pose, then the movements the suit needs (its heading movement) and can use (elbow).

    The heading movement named by ``vcs.heading`` is mandatory for :func:`calibrate`;
    elbow flexion is added when the suit has a forearm, as the usual first functional axis.
    """
    from ..calibration import MOVEMENTS

    kinds = {SEGMENTS[s].kind for s in suit.segments}
    steps = [CalibrationStep("npose", "static", 3.0, _INSTRUCTIONS["npose"])]
    names: list[str] = []
    if suit.vcs_heading:
        names.append(suit.vcs_heading)
    if "forearm" in kinds and "elbow_flexion" not in names:
        names.append("elbow_flexion")
    for n in names:
        if MOVEMENTS[n].segment_kind in kinds:
            steps.append(CalibrationStep(n, "functional", 10.0, _INSTRUCTIONS.get(n, n)))
    return steps


class CalibrationSession:
    """A live calibration of one worker: windows captured from the stream, then :func:`calibrate`.

    Parameters
    ----------
    pipeline : LivePipeline
    worker : str
    steps : sequence of CalibrationStep, optional
        Default :func:`default_calibration_steps`.
    """

    def __init__(self, pipeline: LivePipeline, worker: str, steps: Sequence[CalibrationStep] | None = None) -> None:
        self.pipeline = pipeline
        self.worker = worker
        self.steps = list(steps) if steps is not None else default_calibration_steps(pipeline.suit)
        self.windows: dict[str, list[FrameResult]] = {}
        self.current: str | None = None
        self.result: BodyCalibration | None = None
        self.error: str | None = None

    def step(self, name: str) -> CalibrationStep:
        """The step called ``name``."""
        for s in self.steps:
            if s.name == name:
                return s
        raise InputError(f"calibration step {name!r} is not one of {[s.name for s in self.steps]}")

    def start_capture(self, name: str) -> None:
        """Start recording the frames of a step (replacing an earlier take of it)."""
        self.step(name)
        w = self.pipeline.worker(self.worker)
        self.current = name
        w.capture = []

    def stop_capture(self) -> int:
        """Stop recording; returns the number of frames kept for the step."""
        w = self.pipeline.worker(self.worker)
        frames = w.capture or []
        w.capture = None
        if self.current is None:
            raise InputError("no calibration step is being captured")
        self.windows[self.current] = frames
        self.current = None
        return len(frames)

    def _recording(self, name: str) -> Recording:
        frames = self.windows.get(name) or []
        if len(frames) < 3:
            raise InputError(f"calibration step {name!r}: {len(frames)} frames captured; record the step again")
        frames = sorted(frames, key=lambda f: f.counter)
        t, q, last = [], [], None
        for f in frames:
            if last is not None and f.sample_time_s <= last:
                continue  # a Recording needs strictly increasing times
            last = f.sample_time_s
            t.append(f.sample_time_s)
            q.append(f.q_ECS_TRF)
        rate = self.pipeline.worker(self.worker).rate_hz or self.pipeline.config.rate_hz or 100.0
        return Recording(np.asarray(t) - t[0], self.pipeline.segments, np.stack(q), float(rate),
                         source={"path": f"live:{self.worker}:{name}", "window_offset_s": 0.0})

    def compute(self) -> BodyCalibration:
        """Run :func:`ergocap.calibration.calibrate` on the captured windows (not installed yet).

        Raises
        ------
        InputError
            A step is missing or its data cannot calibrate (the message says which).
        """
        from ..calibration import calibrate

        missing = [s.name for s in self.steps if s.name not in self.windows]
        if missing:
            raise InputError(f"calibration steps not captured yet: {missing}")
        live_suit = replace(self.pipeline.suit, segments={s: s for s in self.pipeline.segments})
        statics = {s.name: self._recording(s.name) for s in self.steps if s.kind == "static"}
        funcs = {s.name: self._recording(s.name) for s in self.steps if s.kind == "functional"}
        cal = calibrate(live_suit, statics, funcs, body=self.pipeline.body)
        self.result = cal
        return cal

    def install(self) -> None:
        """Use the computed calibration for this worker from the next frame on."""
        if self.result is None:
            raise InputError("no calibration computed yet")
        self.pipeline.set_calibration(self.worker, self.result)

    def status(self) -> dict[str, Any]:
        """JSON-ready progress and, once computed, the quality figures."""
        return {
            "worker": self.worker,
            "steps": [{"name": s.name, "kind": s.kind, "duration_s": s.duration_s, "instructions": s.instructions,
                       "frames": len(self.windows.get(s.name, []))} for s in self.steps],
            "capturing": self.current,
            "done": self.result is not None,
            "error": self.error,
            "quality": calibration_quality(self.result) if self.result is not None else None,
        }


def calibration_quality(cal: BodyCalibration) -> dict[str, Any]:
    """The quality figures of a calibration, flattened for display (as ``calibrate-body`` prints)."""
    segs = {}
    for seg, sc in cal.segments.items():
        q = sc.quality
        st = q.get("static", q)
        segs[seg] = {
            "method": sc.method,
            "static_spread_deg": _num(st.get("spread_deg", float("nan"))),
            "planarity": {k: _num(v["planarity"]) for k, v in q.items() if isinstance(v, dict) and "planarity" in v},
            "change_deg": _num(q["change_deg"]) if "change_deg" in q else None,
        }
    vq = cal.vcs.get("quality", {})
    return {"segments": segs, "vcs": {k: (_num(v) if isinstance(v, (int, float)) else v) for k, v in vq.items()}}


# --------------------------------------------------------------------------------------
# Score stages over the ergonomics package's vectorised per-frame kernels.


class IndexScoreStage:
    """Running RULA or REBA: the batch kernel on the frames of a tick, a score histogram per worker.

    Per frame: ``scores[name]`` (the worst side; NaN when a gap leaves the frame unscored).
    Running, per worker: ``<name>_max``, ``<name>_mean``, ``<name>_high_share`` (share of
    scored frames at or above ``high``) and ``<name>_uncovered_s``.

    Parameters
    ----------
    name : str
        ``"rula"`` or ``"reba"``.
    kernel : callable
        ``kernel(angles_rad (N, D), names, side) -> (score (N,), valid (N,))``.
    top : int
        Highest score of the method.
    high : int
        Score from which a frame counts as "high" (RULA 5, REBA 8: "act soon").
    """

    def __init__(self, name: str, kernel: Callable[[Array, Sequence[str], str], tuple[Array, NDArray[np.bool_]]],
                 top: int, high: int) -> None:
        self.name, self.kernel, self.top, self.high = name, kernel, top, high
        self._sides: dict[int, tuple[tuple[str, ...], list[str], NDArray[np.int64] | None]] = {}
        k = name
        self._keys = (f"{k}_max", f"{k}_mean", f"{k}_high_share", f"{k}_uncovered_s")

    def _plan(self, names: Sequence[str]) -> tuple[tuple[str, ...], list[str], NDArray[np.int64] | None]:
        # Keyed by identity (one tuple per kinematics model), the tuple kept alive with the plan.
        hit = self._sides.get(id(names))
        if hit is None or hit[0] is not names:
            sides = [s for s in ("right", "left") if f"{s}_shoulder_flexion" in names]
            swap = None
            if len(sides) == 2:
                # Column order that puts every left angle where its right twin is, and back:
                # the left side scored as "right" on these columns reads the same numbers.
                idx = {n: i for i, n in enumerate(names)}
                swap = np.arange(len(names))
                for n, i in idx.items():
                    for a, b in (("right_", "left_"), ("left_", "right_")):
                        if n.startswith(a) and b + n[len(a):] in idx:
                            swap[i] = idx[b + n[len(a):]]
            hit = (names, sides, swap)
            self._sides[id(names)] = hit
        return hit

    def sides(self, names: Sequence[str]) -> list[str]:
        """Sides with a shoulder angle (RULA/REBA score one arm at a time)."""
        return self._plan(names)[1]

    def batch(self, angles_rad: Array, names: Sequence[str]) -> Array:
        """Per-frame score (worst side; NaN where unscored) of ``(N, D)`` angles: the batch scorer.

        With both arms, the two sides go through **one** kernel call: the frames, then the
        same frames with right and left columns swapped, scored as the right side. The
        kernel is elementwise over frames, so each half equals its own per-side call.
        """
        _, sides, swap = self._plan(names)
        a = np.asarray(angles_rad, dtype=float)
        if swap is not None:
            n = a.shape[0]
            sc, ok = self.kernel(np.concatenate([a, a[:, swap]]), names, "right")
            v = np.where(ok, sc.astype(float), np.nan)
            # The worst side; a side that cannot be scored leaves the frame unscored (NaN
            # propagates through np.maximum), rather than reporting the other side alone.
            return np.maximum(v[:n], v[n:])
        sc, ok = self.kernel(a, names, (sides or ["right"])[0])
        return np.where(ok, sc.astype(float), np.nan)

    def __call__(self, workers: Sequence[WorkerState], frames: Sequence[FrameResult], angles_rad: Array,
                 names: Sequence[str]) -> None:
        sc = self.batch(angles_rad, names).tolist()
        key, high = self.name, self.high
        touched: dict[int, WorkerState] = {}
        for w, f, v in zip(workers, frames, sc):
            # Plain-Python running state ([histogram, scored frames, sum, max, high]): a few
            # int operations per frame, no numpy calls; the running figures once per worker.
            h = w.score_state.get(key)
            if h is None:
                h = w.score_state[key] = [[0] * (self.top + 2), 0, 0, 0, 0]
            f.scores[key] = v
            if v != v:
                h[0][0] += 1
            else:
                iv = int(v)
                h[0][iv] += 1
                h[1] += 1
                h[2] += iv
                if iv >= high:
                    h[4] += 1
                if iv > h[3]:
                    h[3] = iv
            touched[id(w)] = w
        k_max, k_mean, k_high, k_unc = self._keys
        for w in touched.values():
            hist, n, tot, mx, hi = w.score_state[key]
            r = w.scores_running
            if n:
                r[k_max] = float(mx)
                r[k_mean] = tot / n
                r[k_high] = hi / n
            r[k_unc] = hist[0] / (w.rate_hz or float("nan"))


def default_score_stages() -> list[IndexScoreStage]:
    """RULA and REBA stages from :mod:`ergocap.ergonomics` (empty if it is not installed)."""
    stages: list[IndexScoreStage] = []
    try:
        from ..ergonomics.rula import RulaConfig, rula_scores
    except ImportError:
        pass
    else:
        def _rula(a: Array, names: Sequence[str], side: str) -> tuple[Array, NDArray[np.bool_]]:
            r = rula_scores(a, names, RulaConfig(side=side))
            return r.score, r.valid

        stages.append(IndexScoreStage("rula", _rula, 7, 5))
    try:
        from ..ergonomics.reba import RebaConfig, reba_scores
    except ImportError:
        pass
    else:
        import inspect

        side_kw = "side" in inspect.signature(RebaConfig).parameters

        def _reba(a: Array, names: Sequence[str], side: str) -> tuple[Array, NDArray[np.bool_]]:
            r = reba_scores(a, names, RebaConfig(side=side) if side_kw else RebaConfig())
            return r.score, r.valid

        stages.append(IndexScoreStage("reba", _reba, 15, 8))
    return stages
