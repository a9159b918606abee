"""Per-worker state of the live engine: frame order, assembly, coverage, exposure counts, heading.

One :class:`WorkerState` per worker (suit) a source sends. It owns:

- **frame order** by counter: the sender's counters become one increasing counter per
  worker (:class:`~ergocap.io.counters.CounterEpochs`: wrap-around, sender restarts as new
  epochs confirmed by consecutive counters, lone implausible counters dropped), then
  duplicates, late frames that fill a *missing span*;
- **assembly** of frames from per-sensor packets (:class:`Partial`);
- **coverage**: lost-frame spans and per-segment sensor gaps, for the report;
- its row of the **exposure** counts and its calibration's kinematics model;
- its **heading stream** (the calibration's heading method, online) and the last counter
  fed to it, so that lost frames reach the filter as gaps, as in the batch path.

The engine (:class:`ergocap.live.engine.LivePipeline`) calls its methods; it holds no
engine state of its own, and the engine reaches none of its private fields.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from ..calibration.artifact import BodyCalibration
from ..calibration.domain import HeadingSpec, HeadingStream, heading_stream
from ..frames import EarthFrame
from ..io.counters import CounterEpochs
from ..kinematics.motion import KinematicsModel
from .exposure import Exposure, ExposureModel, ExposureStore

__all__ = ["Partial", "WorkerState", "WorkerModels"]

Array = NDArray[np.float64]

#: Lost frames fed to a heading stream as gap rows at most (a longer outage restarts
#: nothing: the filter simply holds its orientation over the rows it was given).
MAX_HEADING_GAP_ROWS = 6000


class Partial:
    """A frame being assembled from per-sensor packets."""

    __slots__ = ("q", "filled", "sample_time_s", "arrival_time_s", "late", "raw")

    def __init__(self, k: int, late: bool) -> None:
        self.q = np.full((k, 4), np.nan)
        self.filled = np.zeros(k, dtype=bool)
        self.sample_time_s = 0.0
        self.arrival_time_s = 0.0
        self.late = late
        self.raw: dict[str, Array] | None = None  # acc/gyr/mag rows, when packets carry them


@dataclass
class WorkerModels:
    """What workers share, built once per calibration: kinematics model, exposure model and counts.

    Attributes
    ----------
    kinematics_for : callable
        ``BodyCalibration -> KinematicsModel`` (cached by the engine: workers with one
        calibration share one model, hence one kernel call per tick).
    exposure_for : callable
        ``KinematicsModel -> ExposureModel``.
    store_for : callable
        ``ExposureModel -> ExposureStore`` (one count matrix per exposure model).
    heading_for : callable
        ``BodyCalibration or None -> HeadingSpec``: the heading method of a worker's frames
        (the calibration's; without one, the suit's).
    segments : tuple of str
    rate_hz : float or None
    suit : Suit or None
        The service's suit (the heading stage's methods take their reference segment from it).
    """

    kinematics_for: Callable[[BodyCalibration], KinematicsModel]
    exposure_for: Callable[[KinematicsModel], ExposureModel]
    store_for: Callable[[ExposureModel], ExposureStore]
    heading_for: Callable[[BodyCalibration | None], HeadingSpec]
    segments: tuple[str, ...]
    rate_hz: float | None = None
    suit: Any = None
    #: Counter epochs (:class:`~ergocap.io.counters.CounterEpochs`): the largest forward
    #: jump believed at once, and the consecutive counters that confirm a new epoch.
    jump_frames: int = 2000
    confirm_frames: int = 4
    _empty: ExposureStore = field(default_factory=lambda: ExposureStore(0, 0, capacity=1))


class WorkerState:
    """Everything the engine keeps for one worker (created on its first packet).

    Parameters
    ----------
    name : str
    models : WorkerModels
    calibration : BodyCalibration or None
        None: calibrate live (frames are counted and recorded, no angles until then).
    """

    def __init__(self, name: str, models: WorkerModels, calibration: BodyCalibration | None) -> None:
        self.name = name
        self.models = models
        self.segments = models.segments
        k = len(self.segments)
        self.rate_hz: float | None = models.rate_hz
        self._t_first: tuple[int, float] | None = None
        # Counter bookkeeping: sender counters -> the worker's counter; base of the epoch,
        # newest counter, missing spans [a, b).
        self.counters = CounterEpochs(models.jump_frames, models.confirm_frames)
        self.c_first: int | None = None
        self.c_max: int | None = None
        self.missing: list[list[int]] = []
        self.gap_spans: list[dict[str, Any]] = []  # closed lost-frame spans (counters and times)
        self.sensor_gaps: list[dict[str, Any]] = []  # per-segment runs of invalid/absent samples
        self.sensor_gaps_open: dict[int, dict[str, Any]] = {}
        self.partials: dict[int, Partial] = {}
        self.frames = 0
        self.frames_late = 0
        self.frames_lost = 0
        self.lost_base = 0
        self.segment_invalid = np.zeros(k, dtype=np.int64)
        self.last: Any = None  # newest processed FrameResult
        self.last_arrival_s = -math.inf  # arrival of the newest processed frame (activity)
        self.capture: list[Any] | None = None  # live calibration window
        self.score_state: dict[str, Any] = {}
        self.scores_running: dict[str, float] = {}
        self.ocra: dict[str, Any] = {}  # running OCRA figures per limb (OcraStage)
        self.heading_spec: HeadingSpec | None = None
        self._earth: tuple[HeadingSpec, EarthFrame] | None = None  # (spec, its earth frame)
        self.heading: HeadingStream | None = None
        self.heading_counter: int | None = None  # last counter fed to the heading stream
        self.heading_time_s: float | None = None  # its sample time
        self.heading_error: str | None = None
        self.calibration: BodyCalibration | None = None
        self.model: KinematicsModel | None = None
        self.exposure_model: ExposureModel | None = None
        self.set_calibration(calibration)

    # -- calibration and heading -----------------------------------------------------------
    def set_calibration(self, calibration: BodyCalibration | None) -> None:
        """Use a calibration from the next frame on; exposure and scores restart (new zero).

        The heading stream carries on when the heading method is unchanged (the filter's
        state is the worker's, not the calibration's) and restarts otherwise.
        """
        self.calibration = calibration
        self.model = self.models.kinematics_for(calibration) if calibration is not None else None
        self.exposure_model = self.models.exposure_for(self.model) if self.model is not None else None
        m = self.exposure_model
        if m is None:
            self.store, self.row = self.models._empty, 0
        else:
            self.store = self.models.store_for(m)
            self.row = self.store.new_row()
        self.lost_base = self.frames_lost
        self.score_state = {}
        self.scores_running = {}
        self.ocra = {}
        spec = self.models.heading_for(calibration)
        if spec != self.heading_spec:
            self.heading_spec = spec
            self.heading = None  # built on the first frame, when the rate is known
            self.heading_counter = None
            self.heading_error = None

    def heading_stream(self) -> HeadingStream | None:
        """The worker's heading stream (built on first use; None, with :attr:`heading_error`
        set, when the method cannot run live or the rate is unknown)."""
        if self.heading is None and self.heading_error is None and self.heading_spec is not None:
            try:
                self.heading = heading_stream(self.heading_spec, self.segments, self.rate_hz, f"worker {self.name!r}",
                                              self.models.suit)
            except ValueError as e:
                self.heading_error = str(e)
        return self.heading

    @property
    def earth(self) -> EarthFrame | None:
        """Frame of the worker's aligned orientations (None before the first heading update)."""
        spec = self.heading_spec
        if spec is None:
            return None
        # Once per heading spec, not per frame: every frame of the worker refers to the
        # same (frozen) EarthFrame, so that a tick allocates no object per frame for it.
        hit = self._earth
        if hit is None or hit[0] is not spec:
            from ..calibration.domain import heading_method

            suit = self.models.suit
            hit = self._earth = (spec, heading_method(spec.method).earth(getattr(suit, "ecs", "ENU"), spec.params, suit))
        return hit[1]

    # -- exposure ----------------------------------------------------------------------------
    @property
    def zone_frames(self) -> NDArray[np.int64]:
        """Frames in each zone so far (a view of the worker's row)."""
        return self.store.zone[self.row]

    @property
    def covered_frames(self) -> NDArray[np.int64]:
        """Frames in which each zoned angle had a value."""
        return self.store.cov[self.row]

    @property
    def uncovered_frames(self) -> NDArray[np.int64]:
        """Processed frames in which each zoned angle had none (lost frames not included)."""
        return self.store.unc[self.row]

    def exposure(self) -> Exposure | None:
        """Running exposure (lost frames count as uncovered for every angle)."""
        if self.exposure_model is None:
            return None
        unc = self.uncovered_frames + max(0, self.frames_lost - self.lost_base)
        return Exposure(self.exposure_model.specs, self.zone_frames.copy(), self.covered_frames.copy(),
                        unc, self.rate_hz or float("nan"))

    # -- times ---------------------------------------------------------------------------------
    def observe_rate(self, counter: int, t: float) -> None:
        """Estimate the rate from the first frames' counters and times (when not configured)."""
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

    # -- frame order ---------------------------------------------------------------------------
    def classify(self, counter: int, late_frames: int) -> str:
        """Where a (worker) counter falls: ``new``, ``partial`` (a frame being assembled),
        ``late`` (fills a missing span), ``too_late`` or ``duplicate``. Nothing is changed."""
        if self.c_max is None or counter > self.c_max:
            return "new"
        if counter in self.partials:
            return "partial"
        if any(a <= counter < b for a, b in self.missing):
            return "too_late" if counter < self.c_max - late_frames else "late"
        return "duplicate"

    def known(self, counter: int) -> bool:
        """A counter at or behind the newest that this epoch can still place (a frame being
        assembled, or one of a missing span, even too late): not a repeat, not a restart."""
        return counter in self.partials or any(a <= counter < b for a, b in self.missing)

    def start(self, counter: int) -> None:
        """The first frame of the worker: it opens no missing span."""
        self.c_first = self.c_max = counter - 1

    def advance(self, counter: int, late_frames: int, max_spans: int) -> int:
        """A new newest counter: the frames skipped over become a missing span.

        Returns the number of frames newly counted as lost."""
        lost = 0
        if counter > self.c_max + 1:
            self.missing.append([self.c_max + 1, counter])
            lost = counter - self.c_max - 1
            self.frames_lost += lost
        self.c_max = counter
        # Spans too old to be filled by a late frame become final gap spans.
        lim = counter - late_frames
        while self.missing and self.missing[0][1] <= lim:
            a, b = self.missing.pop(0)
            self._close_span(a, b, max_spans)
        return lost

    def fill_missing(self, c: int) -> None:
        """A late frame arrived: its counter leaves its missing span."""
        for i, (a, b) in enumerate(self.missing):
            if a <= c < b:
                parts = [[a, c]] if c > a else []
                if c + 1 < b:
                    parts.append([c + 1, b])
                self.missing[i : i + 1] = parts
                self.frames_lost -= 1
                return

    def restart(self, counter: int, t: float, max_spans: int) -> list[tuple[int, Partial]]:
        """The sender restarted: a new epoch from (worker) counter ``counter``, which
        continues the worker's counter (:class:`~ergocap.io.counters.CounterEpochs`), so
        the heading filter, the OCRA chunks and the exposure carry on with no gap rows.
        Old missing spans are closed (their frames cannot come any more).

        Returns the frames still being assembled, to be queued as they are."""
        for a, b in self.missing:
            self._close_span(a, b, max_spans)
        self.missing.clear()
        done = [(c, self.partials.pop(c)) for c in sorted(self.partials)]
        self.c_max = max(self.c_max if self.c_max is not None else counter - 1, counter - 1)
        self.c_first = counter
        # The sender's clock may have restarted too: times of this epoch count from its first frame.
        if math.isfinite(t):
            self._t_first = (counter, t)
        return done

    def expire_partials(self, assembly_frames: int) -> list[tuple[int, Partial]]:
        """Frames still waiting for sensors once ``assembly_frames`` newer counters arrived."""
        lim = self.c_max - assembly_frames
        return [(c, self.partials.pop(c)) for c in [c for c in self.partials if c <= lim]]

    def drain(self) -> list[tuple[int, Partial]]:
        """End of stream: every frame still being assembled."""
        return [(c, self.partials.pop(c)) for c in sorted(self.partials)]

    def _close_span(self, a: int, b: int, max_spans: int) -> None:
        if len(self.gap_spans) < max_spans:
            self.gap_spans.append({"from_counter": a, "to_counter": b, "start_s": self.time_of(a),
                                   "stop_s": self.time_of(b), "frames": b - a})

    # -- per-frame bookkeeping -------------------------------------------------------------------
    def track_sensor_gaps(self, f: Any, max_spans: int) -> None:
        """Open or close per-segment gap runs from one (non-late) frame's validity."""
        if f.late:
            return
        bad = np.flatnonzero(~f.valid)
        opened = self.sensor_gaps_open
        if not opened and bad.size == 0:
            return
        for k in bad:
            k = int(k)
            if k not in opened:
                opened[k] = {"segment": self.segments[k], "start_s": f.sample_time_s, "from_counter": f.counter}
        for k in [k for k in opened if f.valid[k]]:
            g = opened.pop(k)
            g.update(stop_s=f.sample_time_s, to_counter=f.counter, frames=f.counter - g["from_counter"])
            if len(self.sensor_gaps) < max_spans:
                self.sensor_gaps.append(g)

    def coverage(self) -> dict[str, Any]:
        """What the running figures could not cover: lost-frame spans and sensor gaps."""
        open_missing = [
            {"from_counter": a, "to_counter": b, "start_s": self.time_of(a), "stop_s": self.time_of(b), "frames": b - a,
             "may_arrive_late": True}
            for a, b in self.missing
        ]
        sg = list(self.sensor_gaps) + [dict(v, open=True) for v in self.sensor_gaps_open.values()]
        total = self.frames + self.frames_lost
        out = {
            "frames": self.frames,
            "frames_late": self.frames_late,
            "frames_lost": self.frames_lost,
            "frame_coverage": self.frames / total if total else 0.0,
            "lost_spans": self.gap_spans + open_missing,
            "sensor_gaps": sg,
            "segment_invalid_frames": {s: int(n) for s, n in zip(self.segments, self.segment_invalid) if n},
        }
        if self.heading_error:
            out["heading_error"] = self.heading_error
        if self.heading is not None:
            w = self.heading.warnings()
            if w:
                out["heading_warnings"] = w
        return out


def stack_raw(frames: Sequence[Any], attr: str, k: int) -> Array | None:
    """``(B, K, 3)`` raw samples of consecutive frames (NaN rows where a frame lacks them), or
    None when none of them has any."""
    rows = [getattr(f, attr) for f in frames]
    if all(r is None for r in rows):
        return None
    nan = np.full((k, 3), np.nan)
    return np.stack([nan if r is None else r for r in rows])
