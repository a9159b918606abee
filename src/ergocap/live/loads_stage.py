"""The live loads stage: joint moments per frame with the batch filter and kernel.

:class:`LoadsStage` runs, per worker, the loads package's own stage
(:class:`ergocap.loads.LoadsStream`: the centred quintic Savitzky-Golay derivatives and
the Newton-Euler kernel) on its frames as they come, with the wrench of an F/T stream
held per worker (:class:`WrenchHold`). A frame's moments are known half a filter window
(0.17 s at 100-120 Hz) after it arrived; they are written onto that frame
(``torques_Nm``, ``torques_external_Nm``, ``mvc_pct:<side>``, ``torque_share:<side>_<joint>``:
the batch values), and the newest shares are also put on the current frame, which is
what torque rules watch. Against the EN 1005-3 joint-torque limits
(:func:`ergocap.ergonomics.en1005_3.joint_torque_limits`): ``torque_share`` is the
largest ``|τ| / limit`` of the joint's axes, ``mvc_pct`` thesis Eq. 11
(:func:`ergocap.ergonomics.ocra.mvc_from_torques`), both of the part of the moments the
task's ``force_from_torques`` names (:func:`ergocap.ergonomics.ocra.torques_for_force`:
the external wrench's moments by default, as ``assess`` does).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from ..body.model import SEGMENTS, BodyModel
from ..errors import ConfigError
from ..ergonomics.en1005_3 import joint_torque_limits
from ..ergonomics.ocra import mvc_from_torques, torques_for_force
from ..loads import LoadsConfig, LoadsStream, build_loads_model, default_ft_pose, read_ft_pose
from ..rotations import conjugate, rotate

__all__ = ["LoadsSettings", "LoadsStage", "WrenchHold"]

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
        Sensor pose file (``ergocap loads --ft-pose`` format); default
        (:func:`ergocap.loads.default_ft_pose`): sensor frame = hand BCS at the hand's
        CoM, on the body's only arm (a body with two arms needs one).
    mass_kg, cutoff_hz : float or None
        Body mass and derivative cut-off; None: the pipeline's (the suit's ``[subject]
        mass_kg``, the batch commands' filter). Given here, they must agree with it.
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
    mass_kg: float | None = None
    cutoff_hz: float | None = None
    max_age_s: float = 0.1
    height_m: float | None = None
    limits: str = "computed"

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "[loads]") -> "LoadsSettings":
        """Build from the TOML table; unknown keys are an error naming the known ones."""
        known = set(cls.__dataclass_fields__)
        extra = set(d) - known
        if extra:
            raise ConfigError(f"{where}: unknown keys {sorted(extra)}; expected {sorted(known)}")
        try:
            kw = {k: (float(v) if k in ("mass_kg", "cutoff_hz", "max_age_s", "height_m") and v is not None else v)
                  for k, v in d.items()}
            return cls(**kw)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{where}: {e}") from None


class WrenchHold:
    """The recent F/T samples of one worker: a frame takes the newest one that had arrived
    when the frame did (a zero-order hold at the frame's arrival, not at the moment the
    tick is processed — a tick may hold many frames)."""

    __slots__ = ("times", "wrenches", "samples")

    #: Samples kept (a second of a 250 Hz sensor: far more than a tick spans).
    KEEP = 256

    def __init__(self) -> None:
        self.times: deque[float] = deque(maxlen=self.KEEP)
        self.wrenches: deque[Array] = deque(maxlen=self.KEEP)
        self.samples = 0

    @property
    def wrench(self) -> Array:
        """The newest sample (NaN before the first)."""
        return self.wrenches[-1] if self.wrenches else np.full(6, np.nan)

    @property
    def arrival_s(self) -> float:
        """Arrival time of the newest sample (-inf before the first)."""
        return self.times[-1] if self.times else -math.inf

    def push(self, force_N: Array, torque_Nm: Array, arrival_s: float) -> None:
        """Take a new sample (a non-finite one is a gap: it is held as NaN)."""
        w = np.concatenate([np.asarray(force_N, float), np.asarray(torque_Nm, float)])
        self.times.append(float(arrival_s))
        self.wrenches.append(w if w.shape == (6,) else np.full(6, np.nan))
        self.samples += 1

    def at(self, arrival_s: float, max_age_s: float) -> Array:
        """The wrench for a frame that arrived at ``arrival_s``: the newest sample that had
        arrived by then, NaN when it is older than ``max_age_s`` or there is none."""
        for t, w in zip(reversed(self.times), reversed(self.wrenches)):
            if t <= arrival_s:
                return w if arrival_s - t <= max_age_s else np.full(6, np.nan)
        return np.full(6, np.nan)


class _WorkerLoads:
    """One worker's loads stream and the frames waiting for their moments (stream row order)."""

    __slots__ = ("model_id", "origin_pts", "q_BCS_TRF", "stream", "pending", "last_counter", "use_gyr")

    def __init__(self, kin_model: Any, stream: LoadsStream, use_gyr: bool) -> None:
        self.model_id = id(kin_model)
        names = list(kin_model.point_names)
        self.origin_pts = np.array([names.index(SEGMENTS[s].origin_joint) for s in kin_model.segments])
        self.q_BCS_TRF = conjugate(kin_model.q_TRF_BCS)
        self.stream = stream
        self.pending: deque[Any] = deque()  # FrameResult, or None for a lost frame's NaN row
        self.last_counter: int | None = None
        self.use_gyr = use_gyr


class LoadsStage:
    """Joint moments and torque shares per frame (see the module docstring).

    Parameters
    ----------
    body : BodyModel
    settings : LoadsSettings
    ft_pose : FtPose, optional
        Parsed sensor pose (else from ``settings.ft_pose``, else
        :func:`~ergocap.loads.default_ft_pose`).
    config : LoadsConfig, optional
        The pipeline's loads configuration (:meth:`ergocap.pipeline.Pipeline.live` passes it).
    force_from : {"external", "total"}
        Which part of the moments the shares and %MVC are of (the task's ``force_from_torques``).
    """

    name = "loads"

    def __init__(self, body: BodyModel, settings: LoadsSettings, ft_pose: Any = None,
                 config: LoadsConfig | None = None, force_from: str = "external") -> None:
        self.body = body
        self.force_from = force_from
        self.settings = settings
        # The batch path's configuration when the pipeline gives it (mass, inertia model,
        # filter, angular-velocity source); else the [loads] table's mass and cut-off.
        self.config = config or LoadsConfig(mass_kg=settings.mass_kg or 75.0, cutoff_hz=settings.cutoff_hz or 6.0)
        if ft_pose is None and settings.ft_pose:
            ft_pose = read_ft_pose(settings.ft_pose)
        if ft_pose is None:
            ft_pose, _ = default_ft_pose(body, self.config)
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
        """Filter window (frames) at a rate: :func:`~ergocap.loads.savgol_window`."""
        from ..loads import savgol_window

        return savgol_window(rate_hz, self.config.cutoff_hz)

    def delay_frames(self, rate_hz: float) -> int:
        """Frames between a frame's arrival and its moments (half the window)."""
        return self.window(rate_hz) // 2

    # -- the stage -----------------------------------------------------------------------------
    def _state(self, w: Any, f: Any) -> _WorkerLoads | None:
        s = self._workers.get(w.name)
        if s is None or s.model_id != id(w.model):
            if not w.rate_hz or w.model is None:
                return None
            av = self.config.angular_velocity
            use_gyr = av != "orientation" and f.gyr_TRF is not None
            if av == "gyroscope" and f.gyr_TRF is None:
                return None  # as the batch path refuses: no gyroscope, no moments
            stream = LoadsStream(self.model, float(w.rate_hz), self.config.cutoff_hz, use_gyr=use_gyr, with_wrench=True)
            s = _WorkerLoads(w.model, stream, use_gyr)
            self._workers[w.name] = s
        return s

    def _deliver(self, s: _WorkerLoads, rows: Any) -> Any:
        """Write the moments of the rows the stream returned onto their frames; the newest one."""
        done = None
        if not len(rows):
            return None
        tq, ext = rows.torques_Nm, rows.external_Nm
        frames = [s.pending.popleft() for _ in range(len(rows))]
        keep = [i for i, f in enumerate(frames) if f is not None]
        if not keep:
            return None
        frames = [frames[i] for i in keep]
        self._score(frames, tq[keep], ext[keep])
        done = frames[-1]
        return done

    def _score(self, frames: Sequence[Any], tq: Array, ext: Array) -> None:
        used = torques_for_force(tq, ext, self.force_from, "live loads")
        mvc = {s: mvc_from_torques(used, self.names, self.limits, s)[0] for s in self.sides}
        shares = {}
        with np.errstate(invalid="ignore"):
            for k, (cols, lim) in self.joint_cols.items():
                r = np.abs(used[:, cols]) / lim
                v = r.max(axis=1)
                v[~np.isfinite(r).all(axis=1)] = np.nan  # a gap in any axis: not covered
                shares[self.share_keys[k]] = v
        for i, f in enumerate(frames):
            f.torques_Nm = tq[i]
            f.torques_external_Nm = ext[i]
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
            st = s.stream
            k = len(self.model.segments)
            done = None
            if s.last_counter is not None and f.counter > s.last_counter + 1:
                # Lost frames: NaN rows keep the window on the time axis (as the batch path's
                # NaN rows do): moments near a gap are unset, never extrapolated. More than a
                # window of them adds nothing a window does not.
                n = min(f.counter - s.last_counter - 1, st.window)
                s.pending.extend([None] * n)
                done = self._deliver(s, st.update(np.full((n, k, 4), np.nan), np.full((n, k, 3), np.nan),
                                                  np.full((n, k, 3), np.nan) if s.use_gyr else None, np.full((n, 6), np.nan)))
            s.last_counter = f.counter
            com = f.positions_m[s.origin_pts] + rotate(f.q_VCS_BCS, self._com_m)
            gyr = rotate(s.q_BCS_TRF, f.gyr_TRF)[None] if s.use_gyr and f.gyr_TRF is not None else (
                np.full((1, k, 3), np.nan) if s.use_gyr else None)
            wrench = self.hold(w.name).at(f.arrival_time_s, self.settings.max_age_s)
            s.pending.append(f)
            d = self._deliver(s, st.update(f.q_VCS_BCS[None], com[None], gyr, wrench[None]))
            done = d if d is not None else done
            if done is not None and done.torques_Nm is not None:
                self._latest[w.name] = {k2: done.scores[k2] for k2 in (*self.mvc_keys.values(), *self.share_keys.values())}
            latest = self._latest.get(w.name)
            if latest is not None and f is not done:
                f.scores.update(latest)  # what torque rules see now: the newest known shares

    def finish(self, w: Any) -> None:
        """End of stream: the last half-window's moments with the batch path's end fits."""
        s = self._workers.get(w.name)
        if s is None:
            return
        self._deliver(s, s.stream.finish())
