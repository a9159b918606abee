"""Live stages over the loads and OCRA code of the batch path.

Two score stages for :class:`~ergocap.live.pipeline.LivePipeline` (same call shape as
the RULA/REBA stages: ``stage(workers, frames, angles, names)`` once per tick):

- :class:`LoadsStage` — joint moments per frame by the loads package's Newton-Euler
  kernel (:class:`ergocap.loads.LiveLoads`: the batch ``solve`` on one frame, causal
  derivatives) with the wrench of an F/T stream, then, against the EN 1005-3 joint-torque
  limits (:func:`ergocap.ergonomics.en1005_3.joint_torque_limits`), per frame
  ``torque_share:<side>_<joint>`` (largest ``|τ| / limit`` of the joint's axes: what
  torque rules watch) and ``mvc_pct:<side>`` (thesis Eq. 11, by
  :func:`ergocap.ergonomics.ocra.mvc_from_torques`).
- :class:`OcraStage` — running OCRA exposure per limb with the ergonomics package's own
  stateful stages: :class:`~ergocap.ergonomics.ocra.PostureExposure` (time in the
  awkward postures of Table 8, the elbow's movements, the posture multiplier PoM) and
  :class:`~ergocap.ergonomics.ocra.ForceExposure` (time-weighted %MVC, the force
  multiplier FoM). Running scores ``ocra_pom:<side>``, ``ocra_mvc_mean:<side>``,
  ``ocra_fom:<side>``.

Both stateful OCRA stages are chunk-invariant (``update`` on any split of the frames
gives the result of one call on all of them), so the live stage feeds them in chunks of
``chunk_frames`` per worker, in counter order with NaN rows for lost frames: the result
is the batch result on the same take. Workers start their chunks at staggered offsets
so that fifty workers do not all update in the same tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from ..body.model import SEGMENTS, BodyModel
from ..rotations import conjugate, rotate

__all__ = ["LoadsSettings", "LoadsStage", "OcraStage", "WrenchHold"]

Array = NDArray[np.float64]


@dataclass
class LoadsSettings:
    """The ``[loads]`` table of the live config.

    Attributes
    ----------
    ft : str or None
        F/T stream, ``udp:[HOST:]PORT`` or ``lsl:NAME`` (:func:`~ergocap.live.sources.ft.parse_ft_source`).
    worker : str or None
        Worker whose hand holds the sensor (default: the first worker seen).
    ft_pose : str or None
        Sensor pose file (``ergocap loads --ft-pose`` format); default: sensor frame =
        hand BCS at the hand's CoM, on the body's only arm.
    mass_kg, cutoff_hz : float
        :class:`~ergocap.loads.LoadsConfig`.
    max_age_s : float
        A frame takes the newest F/T sample received at most this long before it;
        older (a sensor that stopped) gives no wrench, hence no torques: a gap.
    height_m : float or None
        Stature for the joint-torque limits (default the body's).
    limits : {"computed", "thesis"}
        :func:`~ergocap.ergonomics.en1005_3.joint_torque_limits` source.
    """

    ft: str | None = None
    worker: str | None = None
    ft_pose: str | None = None
    mass_kg: float = 75.0
    cutoff_hz: float = 6.0
    max_age_s: float = 0.1
    height_m: float | None = None
    limits: str = "computed"

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "[loads]") -> "LoadsSettings":
        """Build from the TOML table; unknown keys are an error naming the known ones."""
        from ..io.recording import InputError

        known = set(cls.__dataclass_fields__)
        extra = set(d) - known
        if extra:
            raise InputError(f"{where}: unknown keys {sorted(extra)}; expected {sorted(known)}")
        try:
            kw = {k: (float(v) if k in ("mass_kg", "cutoff_hz", "max_age_s", "height_m") and v is not None else v)
                  for k, v in d.items()}
            return cls(**kw)
        except (TypeError, ValueError) as e:
            raise InputError(f"{where}: {e}") from None


class WrenchHold:
    """The newest F/T sample of one worker, held until the next (zero-order hold)."""

    __slots__ = ("wrench", "arrival_s", "samples")

    def __init__(self) -> None:
        self.wrench = np.full(6, np.nan)
        self.arrival_s = -math.inf
        self.samples = 0

    def push(self, force_N: Array, torque_Nm: Array, arrival_s: float) -> None:
        """Take a new sample (a non-finite one is a gap: it is held as NaN)."""
        w = np.concatenate([np.asarray(force_N, float), np.asarray(torque_Nm, float)])
        self.wrench = w if w.shape == (6,) else np.full(6, np.nan)
        self.arrival_s = float(arrival_s)
        self.samples += 1

    def at(self, arrival_s: float, max_age_s: float) -> Array:
        """The wrench for a frame that arrived at ``arrival_s`` (NaN when stale)."""
        if arrival_s - self.arrival_s > max_age_s:
            return np.full(6, np.nan)
        return self.wrench


class _WorkerLoads:
    """Ring buffers of one worker's last ``window`` frames, for centred derivatives."""

    __slots__ = ("model_id", "origin_pts", "q_BCS_TRF", "com_m", "q", "com", "gyr", "wrench", "frames", "rows",
                 "last_counter", "use_gyr", "c")

    def __init__(self, model: Any, com_m: Array, window: int, coeffs: tuple[Array, Array, Array], use_gyr: bool) -> None:
        self.model_id = id(model)
        names = list(model.point_names)
        self.origin_pts = np.array([names.index(SEGMENTS[s].origin_joint) for s in model.segments])
        self.q_BCS_TRF = conjugate(model.q_TRF_BCS)
        self.com_m = com_m
        k = len(model.segments)
        self.q = np.full((window, k, 4), np.nan)
        self.com = np.full((window, k, 3), np.nan)
        self.gyr = np.full((window, k, 3), np.nan)
        self.wrench = np.full((window, 6), np.nan)
        self.frames: list[Any] = [None] * window
        self.rows = 0  # rows pushed so far (frames and NaN rows for lost frames)
        self.last_counter: int | None = None
        self.use_gyr = use_gyr
        self.c = coeffs  # (window, window) per derivative order: row = evaluation position

    def push(self, q: Array, com: Array, gyr: Array | None, wrench: Array, frame: Any) -> None:
        if self.rows and np.isfinite(q).all():
            # q and -q are one rotation: keep consecutive samples in one hemisphere (the batch
            # path's _continuous), so that the differentiated quaternions are smooth.
            prev = self.q[-1]
            d = np.sum(q * prev, axis=-1)
            if (d < 0).any():
                q = q * np.where(d < 0, -1.0, 1.0)[:, None]
        for buf, row in ((self.q, q), (self.com, com), (self.gyr, gyr), (self.wrench, wrench)):
            buf[:-1] = buf[1:]
            buf[-1] = np.nan if row is None else row
        self.frames[:-1] = self.frames[1:]
        self.frames[-1] = frame
        self.rows += 1


class LoadsStage:
    """Joint moments and torque shares per frame (see the module docstring).

    The derivatives (angular velocity and acceleration, CoM accelerations) are the
    batch path's: the same quintic Savitzky-Golay filter, **centred**, with the batch
    path's off-centre fits at the start and end of the stream. A frame's moments are
    therefore known ``delay_frames`` (half the filter window, 0.17 s at 100-120 Hz) after
    it arrived; they are written onto that frame (``torques_Nm``, ``mvc_pct:<side>``,
    ``torque_share:<joint>``: the batch values), and the newest available shares are
    also put on the current frame, which is what torque rules watch (they see the
    shares with that delay). A causal fit would have no delay but, evaluated at the
    newest sample, amplifies sensor noise several times (up to ~7 N·m at the shoulder on
    the bundled drinking trial, against ~1 N·m of true inertial moment).

    Parameters
    ----------
    body : BodyModel
    settings : LoadsSettings
    ft_pose : FtPose, optional
        Parsed sensor pose (else from ``settings.ft_pose``, else the default mount).
    """

    name = "loads"

    def __init__(self, body: BodyModel, settings: LoadsSettings, ft_pose: Any = None) -> None:
        from ..ergonomics import ocra as _ocra  # noqa: F401  (used per tick: import it now)
        from ..ergonomics.en1005_3 import joint_torque_limits
        from ..loads import HandMount, LoadsConfig, build_loads_model, read_ft_pose
        from ..loads.wrench import FtPose

        self.body = body
        self.settings = settings
        self.config = LoadsConfig(mass_kg=settings.mass_kg, cutoff_hz=settings.cutoff_hz)
        if ft_pose is None and settings.ft_pose:
            ft_pose = read_ft_pose(settings.ft_pose)
        if ft_pose is None:
            # As compute_loads does without a pose: sensor frame = hand BCS at its CoM, one arm.
            m0 = build_loads_model(body, self.config, None)
            side = m0.limbs[0].side
            com = m0.inertia[f"{side}_hand"].com_m
            ft_pose = FtPose((HandMount(side, com, np.array([1.0, 0, 0, 0]), 1.0),), 1.0, "default")
        self.ft_pose = ft_pose
        self.model = build_loads_model(body, self.config, ft_pose)
        self.names: tuple[str, ...] = self.model.names
        self._com_m = np.stack([self.model.inertia[s].com_m for s in self.model.segments])
        h = settings.height_m or body.lengths.height_m
        self.limits: dict[str, float] = joint_torque_limits(h, source=settings.limits)
        self.sides = tuple(lb.side for lb in self.model.limbs)
        # Per joint: the columns with a limit and the limits, for torque_share:<side>_<joint>.
        joints: dict[str, list[int]] = {}
        for j, n in enumerate(self.names):
            if n in self.limits:
                side, joint = n.split("_")[:2]
                joints.setdefault(f"{side}_{joint}", []).append(j)
        self.joint_cols = {k: (np.array(v), np.array([self.limits[self.names[i]] for i in v])) for k, v in joints.items()}
        self.share_keys = {k: f"torque_share:{k}" for k in self.joint_cols}
        self.mvc_keys = {s: f"mvc_pct:{s}" for s in self.sides}
        self.holds: dict[str, WrenchHold] = {}
        self._workers: dict[str, _WorkerLoads] = {}
        self._coeffs: dict[float, tuple[int, tuple[Array, Array, Array]]] = {}
        self._latest: dict[str, dict[str, float]] = {}
        self.frames = 0

    # -- F/T input ---------------------------------------------------------------------------
    def hold(self, worker: str) -> WrenchHold:
        """The wrench hold of a worker (created on first use)."""
        h = self.holds.get(worker)
        if h is None:
            h = self.holds[worker] = WrenchHold()
        return h

    def push_wrench(self, worker: str, force_N: Array, torque_Nm: Array, arrival_s: float) -> None:
        """A new F/T sample for a worker's hand."""
        self.hold(worker).push(force_N, torque_Nm, arrival_s)

    def wants(self, worker: str) -> bool:
        """Whether a worker's frames get loads: the F/T worker (or, unnamed, any with a wrench)."""
        if self.settings.worker is not None:
            return worker == self.settings.worker
        return worker in self.holds

    def window(self, rate_hz: float) -> int:
        """Filter window (frames) at a rate: the batch path's :func:`~ergocap.loads.savgol_window`."""
        return self._coeffs_for(rate_hz)[0]

    def delay_frames(self, rate_hz: float) -> int:
        """Frames between a frame's arrival and its moments (half the window)."""
        return self.window(rate_hz) // 2

    def _coeffs_for(self, rate_hz: float) -> tuple[int, tuple[Array, Array, Array]]:
        from scipy.signal import savgol_coeffs

        from ..loads import savgol_window
        from ..loads.newton_euler import _POLY

        hit = self._coeffs.get(rate_hz)
        if hit is None:
            w = savgol_window(rate_hz, self.config.cutoff_hz)
            dt = 1.0 / rate_hz
            # Row p: the fit evaluated at position p of the window, as the batch filter does
            # (centre for the interior, off-centre for the first and last half-windows).
            c = tuple(np.stack([savgol_coeffs(w, _POLY, deriv=d, delta=dt, pos=p, use="dot") for p in range(w)])
                      for d in (0, 1, 2))
            hit = self._coeffs[rate_hz] = (w, c)  # type: ignore[assignment]
        return hit  # type: ignore[return-value]

    # -- the stage -----------------------------------------------------------------------------
    def _state(self, w: Any, f: Any) -> _WorkerLoads | None:
        s = self._workers.get(w.name)
        if s is None or s.model_id != id(w.model):
            if not w.rate_hz or w.model is None:
                return None
            win, c = self._coeffs_for(float(w.rate_hz))
            s = _WorkerLoads(w.model, self._com_m, win, c, f.gyr_TRF is not None)
            self._workers[w.name] = s
        return s

    def _solve_rows(self, s: _WorkerLoads, positions: Sequence[int]) -> None:
        """Moments of the buffered frames at window positions ``positions`` (batch formulas)."""
        from ..loads import solve  # already imported by __init__ (build_loads_model): no stall
        from ..rotations import multiply

        pos = [p for p in positions if s.frames[p] is not None]
        if not pos:
            return
        c0, c1, c2 = (c[pos] for c in s.c)
        td = lambda c, x: np.tensordot(c, x, axes=(1, 0))  # noqa: E731  (P, w) · (w, K, n)
        q = s.q[pos]
        if s.use_gyr:
            omega, alpha = td(c0, s.gyr), td(c1, s.gyr)
        else:
            qs = conjugate(q)
            omega = 2.0 * multiply(qs, td(c1, s.q))[..., 1:]
            alpha = 2.0 * multiply(qs, td(c2, s.q))[..., 1:]
        acc = td(c2, s.com)
        tq, _ = solve(self.model, q, omega, alpha, acc, s.wrench[pos])
        self._score([s.frames[p] for p in pos], tq)

    def _score(self, frames: Sequence[Any], tq: Array) -> None:
        from ..ergonomics.ocra import mvc_from_torques  # imported by __init__'s en1005_3 import chain

        mvc = {s: mvc_from_torques(tq, self.names, self.limits, s)[0] for s in self.sides}
        shares = {}
        with np.errstate(invalid="ignore"):
            for k, (cols, lim) in self.joint_cols.items():
                r = np.abs(tq[:, cols]) / lim
                v = r.max(axis=1)
                v[~np.isfinite(r).all(axis=1)] = np.nan  # a gap in any axis: not covered
                shares[self.share_keys[k]] = v
        for i, f in enumerate(frames):
            f.torques_Nm = tq[i]
            sc = f.scores
            for side, key in self.mvc_keys.items():
                sc[key] = float(mvc[side][i])
            for key, v in shares.items():
                sc[key] = float(v[i])
            self.frames += 1

    def __call__(self, workers: Sequence[Any], frames: Sequence[Any], angles_rad: Array, names: Sequence[str]) -> None:
        for w, f in zip(workers, frames):
            if f.late or f.q_VCS_BCS is None or not self.wants(w.name):
                continue  # a late frame would break the derivative window's time axis
            s = self._state(w, f)
            if s is None:
                continue
            win = len(s.frames)
            h = win // 2
            if s.last_counter is not None and f.counter > s.last_counter + 1:
                # Lost frames: NaN rows keep the window on the time axis (as the batch path's
                # NaN rows do): moments near a gap are unset, never extrapolated.
                for _ in range(min(f.counter - s.last_counter - 1, win)):
                    s.push(np.full(s.q.shape[1:], np.nan), np.full(s.com.shape[1:], np.nan), None, np.full(6, np.nan), None)
                    if s.rows >= win:
                        self._solve_rows(s, [h])
            s.last_counter = f.counter
            com = f.positions_m[s.origin_pts] + rotate(f.q_VCS_BCS, s.com_m)
            gyr = rotate(s.q_BCS_TRF, f.gyr_TRF) if s.use_gyr and f.gyr_TRF is not None else None
            wrench = self.hold(w.name).at(f.arrival_time_s, self.settings.max_age_s)
            s.push(f.q_VCS_BCS, com, gyr, wrench, f)
            if s.rows == win:
                self._solve_rows(s, range(h + 1))  # the first frames: the batch path's start fits
            elif s.rows > win:
                self._solve_rows(s, [h])
            done = s.frames[h] if s.rows >= win else None
            if done is not None and done.torques_Nm is not None:
                self._latest[w.name] = {k: done.scores[k] for k in (*self.mvc_keys.values(), *self.share_keys.values())}
            latest = self._latest.get(w.name)
            if latest is not None and f is not done:
                f.scores.update(latest)  # what torque rules see now: the newest known shares

    def finish(self, w: Any) -> None:
        """End of stream: the last half-window's moments with the batch path's end fits."""
        s = self._workers.get(w.name)
        if s is None or s.rows < len(s.frames):
            return
        win = len(s.frames)
        self._solve_rows(s, range(win // 2 + 1, win))


@dataclass
class _LimbOcra:
    posture: Any
    force: Any


@dataclass
class _WorkerOcra:
    model_id: int
    names: tuple[str, ...]
    limbs: dict[str, _LimbOcra]
    fed_counter: int | None = None
    late_skipped: int = 0
    buf: list[tuple[int, Array, Any]] = field(default_factory=list)
    next_at: int = 0
    result: dict[str, Any] = field(default_factory=dict)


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
    """

    name = "ocra"

    def __init__(self, chunk_frames: int = 100, tables_version: str | None = None, interpolation: str = "linear",
                 max_lost_rows: int = 6000, loads: LoadsStage | None = None, reorder_frames: int = 5) -> None:
        # Imported here, not on the first frame: an import in the packet path is a 10 ms stall.
        from ..ergonomics.ocra import ForceExposure, PostureConfig, PostureExposure
        from ..ergonomics.ocra_tables import get_tables

        self._classes = (ForceExposure, PostureConfig, PostureExposure)
        self.loads = loads
        self.reorder_frames = max(0, int(reorder_frames))
        self.chunk = max(1, int(chunk_frames))
        self.tables = get_tables(tables_version) if tables_version else get_tables()
        self.interpolation = interpolation
        self.max_lost_rows = max_lost_rows
        self._workers: dict[str, _WorkerOcra] = {}
        self._due: dict[str, tuple[Any, _WorkerOcra]] = {}

    def _state(self, w: Any, names: tuple[str, ...]) -> _WorkerOcra | None:
        ForceExposure, PostureConfig, PostureExposure = self._classes
        s = self._workers.get(w.name)
        if s is None or s.model_id != id(w.model):
            limbs = {}
            for side in ("right", "left"):
                if any(n.startswith(side + "_") and n.split("_")[1] in ("shoulder", "elbow", "wrist") for n in names):
                    limbs[side] = _LimbOcra(PostureExposure(PostureConfig(side, names, self.tables)),
                                            ForceExposure(self.tables, self.interpolation))
            if not limbs:
                return None
            s = _WorkerOcra(id(w.model), names, limbs)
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
            s.buf.append((f.counter, angles_rad[j], f))
            if len(s.buf) >= s.next_at:
                due[w.name] = (w, s)

    def run_due(self) -> None:
        """Update the stateful stages of the workers whose chunk is full (background work:
        the pipeline runs it after the tick's scores, the service after their delivery)."""
        due, self._due = self._due, {}
        for w, s in due.values():
            self._feed(s, self.settle_frames(w))
            s.next_at = self.chunk
            self._publish(w, s)

    def settle_frames(self, w: Any) -> int:
        """Newest frames kept back from an update: the loads stage's delay (their %MVC is not known yet)."""
        if self.loads is None or not w.rate_hz or not self.loads.wants(w.name):
            return self.reorder_frames
        return max(self.loads.delay_frames(float(w.rate_hz)) + 1, self.reorder_frames)

    def _feed(self, s: _WorkerOcra, settle: int = 0) -> None:
        """Hand the buffered frames to the stateful stages, in counter order, lost frames as NaN.

        The newest ``settle`` counters stay buffered (their %MVC comes later)."""
        if not s.buf:
            return
        buf = sorted(s.buf, key=lambda x: x[0])
        if settle:
            lim = buf[-1][0] - settle
            s.buf = [x for x in buf if x[0] > lim]
            buf = [x for x in buf if x[0] <= lim]
        else:
            s.buf = []
        last = s.fed_counter
        if last is not None:
            keep = [x for x in buf if x[0] > last]
            s.late_skipped += len(buf) - len(keep)  # came after its chunk was fed (it was a NaN row there)
            buf = keep
        if not buf:
            return
        # One angle block for every limb, NaN rows where counters are missing (lost frames).
        c = np.array([x[0] for x in buf])
        a = np.stack([x[1] for x in buf])
        start = c[0] if last is None else last + 1
        jumps = np.diff(np.concatenate(([start - 1], c))) - 1
        if jumps.any():
            gaps = np.minimum(jumps, self.max_lost_rows)
            pos = np.repeat(np.arange(len(buf)), gaps)  # NaN rows go before the frame after the gap
            a = np.insert(a, pos, np.nan, axis=0)
        else:
            pos = None
        s.fed_counter = int(c[-1])
        for side, lb in s.limbs.items():
            key = f"mvc_pct:{side}"
            m = np.array([x[2].scores.get(key, math.nan) for x in buf])
            if pos is not None:
                m = np.insert(m, pos, np.nan)
            lb.posture.update(a)
            lb.force.update(m)

    def _publish(self, w: Any, s: _WorkerOcra) -> None:
        r = w.scores_running
        for side, lb in s.limbs.items():
            out: dict[str, Any] = {}
            try:
                pr = lb.posture.result()
                r[f"ocra_pom:{side}"] = pr.multiplier
                out["posture"] = {"multiplier": pr.multiplier, "driver": pr.driver, "shares": pr.shares,
                                  "joint_multipliers": pr.joint_multipliers, "gap_share": pr.gap_share,
                                  "missing": pr.missing, "source": pr.source}
            except ValueError as e:  # nothing measurable yet
                out["posture"] = {"multiplier": None, "error": str(e)}
            fe = lb.force
            if fe.frames:
                fom, how = fe.multiplier()
                r[f"ocra_mvc_mean:{side}"] = fe.mean_pct
                r[f"ocra_fom:{side}"] = fom
                out["force"] = {"mvc_mean_pct": fe.mean_pct, "peak_share": fe.peak_share, "multiplier": fom,
                                "how": how, "frames": fe.frames, "gap_frames": fe.gap_frames}
            else:
                out["force"] = {"multiplier": None, "frames": 0, "gap_frames": fe.gap_frames}
            out["late_skipped"] = s.late_skipped
            s.result[side] = out
        w.ocra = s.result

    def finish(self, w: Any) -> dict[str, Any]:
        """Feed a worker's buffered frames now and return its running OCRA figures."""
        s = self._workers.get(w.name)
        if s is None:
            return {}
        self._feed(s)
        self._publish(w, s)
        return s.result

    def limb_stages(self, worker: str) -> dict[str, tuple[Any, Any]]:
        """``{side: (PostureExposure, ForceExposure)}`` of a worker (after :meth:`finish`)."""
        s = self._workers.get(worker)
        return {} if s is None else {k: (v.posture, v.force) for k, v in s.limbs.items()}
