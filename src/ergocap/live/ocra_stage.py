"""The live OCRA stage: the running OCRA index per limb with the batch stages.

:class:`OcraStage` keeps, per worker and limb, the ergonomics package's own stateful
stages: :class:`~ergocap.ergonomics.ocra.PostureExposure` (time in the awkward postures
of Table 8, the elbow's movements, the posture multiplier PoM) and
:class:`~ergocap.ergonomics.ocra.ForceExposure` (time-weighted %MVC, the force multiplier
FoM), and the trunk/neck counts of the body-region lights
(:class:`~ergocap.ergonomics.regions.AxialExposure`). With a task file it computes, after
every update, the OCRA index the shift would have if it went on as so far: the batch
:func:`~ergocap.ergonomics.ocra.compute_ocra` with the measured posture, the measured
force (live loads) or the task's, the task's other multipliers, and the work cycle
detected in the last minutes of the stream (:func:`~ergocap.ergonomics.ocra.detect_cycles`),
which sets the action frequency when the task says ``cycle_time_s = "measured"``.

Running scores (``WorkerState.scores_running``): ``ocra_pom:<side>``, ``ocra_mvc_mean:<side>``,
``ocra_fom:<side>``; with a task ``ocra_index:<side>``, ``ocra_band:<side>`` (0 green,
1 yellow, 2 red: ISO 11228-3's bands), ``ocra_frequency:<side>`` (actions/min); the
detected ``cycle_period_s``; ``region:<region>`` (0 green, 1 yellow, 2 red,
:func:`~ergocap.ergonomics.regions.region_lights`). ``WorkerState.ocra`` holds the
breakdown (multipliers and their sources, shares, region lights and why).

Both are chunk-invariant (``update`` on any split of the frames gives the result of one
call on all of them), so the stage feeds them in chunks of ``chunk_frames`` per worker,
in counter order with NaN rows for lost frames: the result is the batch result on the
same take, which is how ``assess --live`` gets the OCRA index of ``assess``. Workers
start their chunks at staggered offsets so that fifty workers do not all update in the
same tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import ErgocapError
from ..ergonomics.ocra import ForceExposure, PostureConfig, PostureExposure, compute_ocra, detect_cycles
from ..ergonomics.ocra_tables import get_tables
from ..ergonomics.regions import AxialExposure, region_lights
from .loads_stage import LoadsStage

__all__ = ["OcraStage"]

Array = NDArray[np.float64]


@dataclass
class _LimbOcra:
    posture: Any
    force: Any


@dataclass
class _WorkerOcra:
    model_id: int
    names: tuple[str, ...]
    limbs: dict[str, _LimbOcra]
    axial: AxialExposure
    cycle_cols: list[int]
    fed_counter: int | None = None
    late_skipped: int = 0
    # The buffered frames as three parallel lists (counter, angles, the frame's scores dict)
    # rather than a tuple and the FrameResult per frame: a second of fifty workers' frames
    # then holds no object the garbage collector has to traverse (ints, arrays and dicts of
    # floats are not tracked), and a young-generation collection stays short.
    buf_c: list[int] = field(default_factory=list)
    buf_a: list[Array] = field(default_factory=list)
    buf_s: list[dict[str, float]] = field(default_factory=list)
    next_at: int = 0
    result: dict[str, Any] = field(default_factory=dict)
    # Decimated arm angles of the last minutes (cycle detection): counters and rows.
    cyc_c: list[int] = field(default_factory=list)
    cyc_a: list[Array] = field(default_factory=list)
    cycle: dict[str, Any] = field(default_factory=dict)
    cycle_at: int = 0


class OcraStage:
    """Running OCRA posture and force exposure per limb (see the module docstring).

    Parameters
    ----------
    chunk_frames : int
        Frames buffered per worker between updates of the stateful stages (and of the
        running figures): 100 is a second at 100 Hz (OCRA exposure is a figure of minutes).
    tables_version : str, optional
        OCRA table version (default the package's).
    interpolation : {"linear", "column"}
        Table 12 interpolation for FoM.
    max_lost_rows : int
        NaN rows inserted at most for one run of lost frames (a longer run ends the
        movement in progress just the same; the gap share then under-counts it).
    loads : LoadsStage, optional
        Where the per-frame %MVC comes from; frames newer than its delay wait.
    reorder_frames : int
        The newest frames also wait this many counters, so that a frame arriving out of
        order by up to that much is still fed in its place (later ones are skipped and
        counted: their slot was a NaN row).
    task : TaskFile, optional
        The OCRA task (cycle, actions, shift): with it, the running index.
    cycle_window_s, cycle_every_s, cycle_rate_hz : float
        Cycle detection over the last ``cycle_window_s`` of arm angles (decimated to about
        ``cycle_rate_hz``), redone every ``cycle_every_s``.
    """

    name = "ocra"

    def __init__(self, chunk_frames: int = 100, tables_version: str | None = None, interpolation: str = "linear",
                 max_lost_rows: int = 6000, loads: LoadsStage | None = None, reorder_frames: int = 5,
                 task: Any = None, cycle_window_s: float = 120.0, cycle_every_s: float = 5.0,
                 cycle_rate_hz: float = 20.0) -> None:
        self.task = task
        self.cycle_window_s, self.cycle_every_s, self.cycle_rate_hz = cycle_window_s, cycle_every_s, cycle_rate_hz
        self.loads = loads
        self.reorder_frames = max(0, int(reorder_frames))
        self.chunk = max(1, int(chunk_frames))
        self.tables = get_tables(tables_version) if tables_version else get_tables()
        self.interpolation = interpolation
        self.max_lost_rows = max_lost_rows
        self._workers: dict[str, _WorkerOcra] = {}
        self._due: dict[str, tuple[Any, _WorkerOcra]] = {}

    def _state(self, w: Any, names: tuple[str, ...]) -> _WorkerOcra | None:
        s = self._workers.get(w.name)
        if s is None or s.model_id != id(w.model):
            limbs = {}
            for side in ("right", "left"):
                if any(n.startswith(side + "_") and n.split("_")[1] in ("shoulder", "elbow", "wrist") for n in names):
                    limbs[side] = _LimbOcra(PostureExposure(PostureConfig(side, names, self.tables)),
                                            ForceExposure(self.tables, self.interpolation))
            if not limbs:
                return None
            cols = [i for i, n in enumerate(names) if n.split("_")[1] in ("shoulder", "elbow", "wrist")]
            s = _WorkerOcra(id(w.model), names, limbs, AxialExposure(names), cols)
            # Stagger: worker k's first update comes after (k * 7) % chunk + 1 frames.
            s.next_at = (len(self._workers) * 7) % self.chunk + 1
            self._workers[w.name] = s
        return s

    def __call__(self, workers: Sequence[Any], frames: Sequence[Any], angles_rad: Array, names: Sequence[str]) -> None:
        names = tuple(names)
        due = self._due
        for j, (w, f) in enumerate(zip(workers, frames)):
            s = self._state(w, names)
            if s is None:
                continue
            s.buf_c.append(f.counter)
            s.buf_a.append(angles_rad[j])
            s.buf_s.append(f.scores)
            if len(s.buf_c) >= s.next_at:
                due[w.name] = (w, s)

    def run_due(self) -> None:
        """Update the stateful stages of the workers whose chunk is full (background work:
        the pipeline runs it after the tick's scores, the service after their delivery)."""
        due, self._due = self._due, {}
        for w, s in due.values():
            self._feed(s, self.settle_frames(w), w.rate_hz)
            s.next_at = self.chunk
            self._publish(w, s)

    def settle_frames(self, w: Any) -> int:
        """Newest frames kept back from an update: the loads stage's delay (their %MVC is not known yet)."""
        if self.loads is None or not w.rate_hz or not self.loads.wants(w.name):
            return self.reorder_frames
        return max(self.loads.delay_frames(float(w.rate_hz)) + 1, self.reorder_frames)

    def _feed(self, s: _WorkerOcra, settle: int = 0, rate_hz: float | None = None) -> None:
        """Hand the buffered frames to the stateful stages, in counter order, lost frames as NaN.

        The newest ``settle`` counters stay buffered (their %MVC comes later)."""
        if not s.buf_c:
            return
        buf = sorted(zip(s.buf_c, s.buf_a, s.buf_s), key=lambda x: x[0])
        s.buf_c, s.buf_a, s.buf_s = [], [], []
        if settle:
            lim = buf[-1][0] - settle
            for x in buf:
                if x[0] > lim:
                    s.buf_c.append(x[0])
                    s.buf_a.append(x[1])
                    s.buf_s.append(x[2])
            buf = [x for x in buf if x[0] <= lim]
        last = s.fed_counter
        if last is not None:
            keep = [x for x in buf if x[0] > last]
            s.late_skipped += len(buf) - len(keep)  # came after its chunk was fed (it was a NaN row there)
            buf = keep
        if not buf:
            return
        # One frame per counter: the worker's counters only move forward (new epochs
        # continue them), but a repeat must never make a negative gap (np.repeat raises).
        uniq = [buf[0]]
        for x in buf[1:]:
            if x[0] != uniq[-1][0]:
                uniq.append(x)
        s.late_skipped += len(buf) - len(uniq)
        buf = uniq
        # One angle block for every limb, NaN rows where counters are missing (lost frames).
        c = np.array([x[0] for x in buf])
        a = np.stack([x[1] for x in buf])
        start = c[0] if last is None else last + 1
        jumps = np.diff(np.concatenate(([start - 1], c))) - 1
        if jumps.any():
            gaps = np.clip(jumps, 0, self.max_lost_rows)
            pos = np.repeat(np.arange(len(buf)), gaps)  # NaN rows go before the frame after the gap
            a = np.insert(a, pos, np.nan, axis=0)
        else:
            pos = None
        s.fed_counter = int(c[-1])
        s.axial.update(a)
        self._keep_for_cycles(s, start, a, rate_hz)
        for side, lb in s.limbs.items():
            key = f"mvc_pct:{side}"
            m = np.array([x[2].get(key, math.nan) for x in buf])
            if pos is not None:
                m = np.insert(m, pos, np.nan)
            lb.posture.update(a)
            lb.force.update(m)

    def _keep_for_cycles(self, s: _WorkerOcra, first_counter: int, a: Array, rate: float | None) -> None:
        """Keep every k-th row (about ``cycle_rate_hz``) of the arm angles, the last ``cycle_window_s``."""
        if not rate or not s.cycle_cols:
            return
        k = max(1, int(round(rate / self.cycle_rate_hz)))
        counters = first_counter + np.arange(a.shape[0])
        pick = np.flatnonzero(counters % k == 0)
        s.cyc_c.extend(int(c) for c in counters[pick])
        s.cyc_a.extend(a[pick][:, s.cycle_cols])
        keep = int(self.cycle_window_s * rate / k)
        if len(s.cyc_c) > keep:
            del s.cyc_c[:-keep], s.cyc_a[:-keep]

    def _detect(self, w: Any, s: _WorkerOcra) -> dict[str, Any]:
        """The work cycle of the last minutes (redone every ``cycle_every_s``)."""
        rate = float(w.rate_hz or 0.0)
        if not rate or len(s.cyc_c) < 8:
            return s.cycle
        if s.fed_counter is not None and s.fed_counter < s.cycle_at:
            return s.cycle
        s.cycle_at = (s.fed_counter or 0) + int(self.cycle_every_s * rate)
        t = (np.asarray(s.cyc_c, float) - s.cyc_c[0]) / rate
        s.cycle = detect_cycles(t, np.stack(s.cyc_a))
        s.cycle["window_s"] = float(t[-1] - t[0]) if t.size else 0.0
        return s.cycle

    def _publish(self, w: Any, s: _WorkerOcra) -> None:
        r = w.scores_running
        posture, force = {}, {}
        for side, lb in s.limbs.items():
            out: dict[str, Any] = {}
            try:
                pr = lb.posture.result()
                posture[side] = pr
                r[f"ocra_pom:{side}"] = pr.multiplier
                out["posture"] = {"multiplier": pr.multiplier, "driver": pr.driver, "shares": pr.shares,
                                  "labels": pr.labels, "joint_multipliers": pr.joint_multipliers,
                                  "gap_share": pr.gap_share, "missing": pr.missing, "source": pr.source}
            except ValueError as e:  # nothing measurable yet
                out["posture"] = {"multiplier": None, "error": str(e)}
            fe = lb.force
            if fe.frames:
                fom, how = fe.multiplier()
                force[side] = (fom, how)
                r[f"ocra_mvc_mean:{side}"] = fe.mean_pct
                r[f"ocra_fom:{side}"] = fom
                out["force"] = {"mvc_mean_pct": fe.mean_pct, "peak_share": fe.peak_share, "multiplier": fom,
                                "how": how, "frames": fe.frames, "gap_frames": fe.gap_frames}
            else:
                out["force"] = {"multiplier": None, "frames": 0, "gap_frames": fe.gap_frames}
            out["late_skipped"] = s.late_skipped
            s.result[side] = out
        cyc = self._detect(w, s)
        if cyc.get("period_s"):
            r["cycle_period_s"] = cyc["period_s"]
        s.result["cycle"] = dict(cyc)
        if self.task is not None:
            s.result["index"] = self._index(r, posture, force, cyc)
        lights = region_lights(posture, s.axial, self.tables)
        for k, v in lights.items():
            r[f"region:{k}"] = math.nan if v["level"] is None else float(v["level"])
        s.result["regions"] = lights
        w.ocra = s.result

    def _index(self, r: dict[str, float], posture: dict[str, Any], force: dict[str, Any],
               cyc: dict[str, Any]) -> dict[str, Any]:
        """The running OCRA index per limb (the batch function on the figures so far)."""
        task = self.task
        try:
            if task.measured_cycle:
                if not cyc.get("period_s"):
                    return {"error": "cycle_time_s is 'measured': no repeating cycle detected yet"}
                task = task.with_cycle_time(task.tasks[0].name, cyc["period_s"])
            res = compute_ocra(task, posture, force, task.tasks[0].name)
        except ErgocapError as e:  # e.g. no posture measured yet, or no force information
            return {"error": str(e)}
        out: dict[str, Any] = {}
        bands = {"green": 0.0, "yellow": 1.0, "red": 2.0}
        for side, lo in res.items():
            r[f"ocra_index:{side}"] = lo.ocra_index
            r[f"ocra_band:{side}"] = bands[lo.risk_band]
            r[f"ocra_frequency:{side}"] = lo.multipliers["frequency_per_min"]
            out[side] = {"ocra_index": lo.ocra_index, "risk_band": lo.risk_band, "risk_band_5": lo.risk_band_5,
                         "multipliers": lo.multipliers, "sources": lo.sources, "notes": lo.notes}
        return out

    def finish(self, w: Any) -> dict[str, Any]:
        """Feed a worker's buffered frames now and return its running OCRA figures."""
        s = self._workers.get(w.name)
        if s is None:
            return {}
        self._feed(s, 0, w.rate_hz)
        s.cycle_at = 0  # the end of the stream: detect over the last window now
        self._publish(w, s)
        return s.result

    def limb_stages(self, worker: str) -> dict[str, tuple[Any, Any]]:
        """``{side: (PostureExposure, ForceExposure)}`` of a worker (after :meth:`finish`)."""
        s = self._workers.get(worker)
        return {} if s is None else {k: (v.posture, v.force) for k, v in s.limbs.items()}
