"""One heading for every IMU of a recording: the online estimator and its batch form.

:class:`HeadingEstimator` holds explicit state and takes blocks of frames
(``update(time_s, q, mag, gyr)``); it returns every frame at once, corrected into one
common earth frame — the fusion frame of the reference sensor, tagged
``"common:<segment>"`` — with per-sample :class:`~ergocap.heading.report.HeadingFlag`
evidence flags. Batch (:func:`estimate_headings`) is that update over the whole
recording, so live and offline results are the same numbers.

Why the result does not depend on how frames are split into blocks: the estimate changes
only at fixed sample counts (1, 2, 4 … then every ``epoch_s``), each update uses exactly
the samples of its epoch and runs when the epoch's last sample arrives, and each sample is
corrected with the estimate of the last epoch closed at or before it (causal, no
look-ahead; the very first sample is corrected from its own reading). Gating a sample uses
the state before its epoch closes, so a sample's output and its contribution are fixed
when it arrives.

Per sensor the correction is the heading of its own fusion frame in the reference's,
``q_common_TRF = Rz(δ) ⊗ q_ECS_TRF`` with ``δ = ψ(M_ref) − ψ(M)`` from the magnetic
field model of :mod:`ergocap.heading.magnetic`, optionally refined by the kinematic
constraints of 1- and 2-DoF joints (:mod:`ergocap.heading.constraints`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..frames import EarthFrame
from ..io.recording import Recording
from ..rotations import as_matrix, conjugate, multiply, rotate
from .config import HeadingConfig, config_of
from .magnetic import (FieldState, dip_rad, field_residual, heading_rad, heading_sd_rad, normal_equations,
                       normal_equations_many, solve_field)
from .prior import MagnetometerPrior
from .report import HeadingFlag, HeadingReport, SpanTracker

__all__ = ["HeadingBlock", "HeadingEstimator", "HeadingResult", "estimate_headings", "estimate_headings_offline", "frame_tag"]

Array = NDArray[np.float64]
F = HeadingFlag


_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def frame_tag(reference: str) -> str:
    """The earth-frame tag of the stage's output: ``"common:<reference segment>"``."""
    return f"common:{reference}"


def _wrap(x: float) -> float:
    return float(math.remainder(x, 2 * math.pi))


@dataclass
class HeadingBlock:
    """Output of one :meth:`HeadingEstimator.update`.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (n,)
    q : numpy.ndarray, shape (n, S, 4)
        ``q_common_TRF``: every sensor in the frame named by :attr:`frame`; NaN in gaps.
    frame : str
        ``"common:<reference segment>"``.
    flags : numpy.ndarray of uint16, shape (n, S)
        :class:`~ergocap.heading.report.HeadingFlag` bits.
    offset_rad : numpy.ndarray, shape (n, S)
        Heading correction applied to each sample (0 where none).
    """

    time_s: Array
    q: Array
    frame: str
    flags: NDArray[np.uint16]
    offset_rad: Array


@dataclass
class _Sensor:
    """Per-sensor state besides the field model."""

    name: str
    prior_b: Array
    prior_info: Array
    prior_strength: float | None = None
    prior_dip: float | None = None
    has_mag: bool = True
    trusted: bool = False
    ever_trusted: bool = False
    delta: float = 0.0  # last trusted correction (rad)
    delta_sd: float = math.inf
    inconsistent: bool = False
    reason: str = "no magnetometer sample accepted yet"
    last_q: Array | None = None


class HeadingEstimator:
    """Online heading estimator for the sensors of one suit.

    Parameters
    ----------
    segments : sequence of str or None
        Segment of each input column (``None``: the column is passed through unchanged).
    rate_hz : float
        Sample rate (epochs and time constants are counted in samples).
    config : HeadingConfig
    reference : str, optional
        Segment of the reference sensor; default ``config.reference``, else the first
        segment.
    prior : MagnetometerPrior, optional
        Session hard-iron offsets and fields (from :func:`~ergocap.heading.prior.fit_magnetometer_prior`).
    constraints : JointConstraints, optional
        Joint axes for ``method = "magnetometer+constraints"`` (built from a body
        calibration by :func:`~ergocap.heading.constraints.joint_constraints`).

    Attributes
    ----------
    frame : str
        Tag of the output frame.
    """

    def __init__(
        self,
        segments: Sequence[str | None],
        rate_hz: float,
        config: HeadingConfig,
        reference: str | None = None,
        prior: MagnetometerPrior | None = None,
        constraints: Any = None,
    ) -> None:
        self.segments = tuple(segments)
        self.names = tuple(s if s is not None else f"column {j}" for j, s in enumerate(self.segments))
        self.config = config
        self.rate_hz = float(rate_hz)
        ref = reference or config.reference or next((s for s in self.segments if s is not None), None)
        if ref not in self.segments:
            raise InputError(f"heading reference {ref!r} is not among the recording's segments {[s for s in self.segments if s]}")
        self.reference = ref
        self.ref = self.segments.index(ref)
        self.frame = frame_tag(ref)
        self.S = len(self.segments)
        self.K = max(1, int(round(config.epoch_s * self.rate_hz)))
        self.n_seen = 0
        self._epoch_len = 0
        self._next_boundary = 1
        self._pend: list[tuple[Array, Array, NDArray[np.bool_], NDArray[np.bool_]]] = []
        lam = config.hard_iron_prior_weight_s * self.rate_hz
        self.sensors: list[_Sensor] = []
        for s in self.names:
            sp = prior.sensors.get(s) if prior is not None else None
            if sp is not None:
                self.sensors.append(_Sensor(s, sp.hard_iron.copy(), sp.info.copy(), sp.field_strength, sp.dip_rad))
            else:
                self.sensors.append(_Sensor(s, np.zeros(3), lam * np.eye(3)))
        self.fields = [FieldState.empty() for _ in range(self.S)]
        self.min_count = config.min_evidence_s * self.rate_hz
        self.reacquire_n = int(round(config.reacquire_s * self.rate_hz))
        self.constraints = constraints if config.uses_constraints else None
        self._spans = SpanTracker(self.names, config.warn_min_s)
        self._events: list[str] = []
        self._refresh_model()

    # ------------------------------------------------------------------ public API

    @classmethod
    def for_suit(
        cls,
        suit: Any,
        sensor_ids: Sequence[str],
        rate_hz: float,
        config: HeadingConfig | None = None,
        prior: MagnetometerPrior | None = None,
        constraints: Any = None,
        files: Sequence[str] | None = None,
    ) -> "HeadingEstimator":
        """An estimator for a live stream: columns are ``sensor_ids``, matched to segments by the suit.

        ``config`` defaults to the suit's ``[heading]``; ``constraints`` (a
        :class:`~ergocap.heading.constraints.JointConstraints`) is bound to the columns here.
        """
        cfg = config if config is not None else config_of(suit)
        S = len(sensor_ids)
        probe = Recording(np.zeros(0), tuple(sensor_ids), np.zeros((0, S, 4)), rate_hz,
                          source={"files": list(files) if files is not None else [""] * S})
        segs = _segments_of(probe, suit)
        bound = None if constraints is None else constraints.for_recording(segs, rate_hz, cfg)
        return cls(segs, rate_hz, cfg, reference=cfg.reference or suit.vcs_segment, prior=prior, constraints=bound)

    def update(self, time_s: Array, q: Array, mag: Array | None = None, gyr: Array | None = None,
               acc: Array | None = None) -> HeadingBlock:
        """Correct a block of frames and learn from it.

        Parameters
        ----------
        time_s : numpy.ndarray, shape (n,)
        q : numpy.ndarray, shape (n, S, 4)
            Each sensor's own fusion orientation ``q_ECS_TRF``; NaN in gaps.
        mag : numpy.ndarray, shape (n, S, 3), optional
            Magnetometer readings (TRF, any unit); NaN where missing.
        gyr : numpy.ndarray, shape (n, S, 3), optional
            Gyroscope (rad/s), for the rate limit; without it the rate comes from
            consecutive orientations.
        acc : numpy.ndarray, shape (n, S, 3), optional
            Accepted so that a block of frames can be passed whole; not used (the fusion's
            orientation already gives the vertical, and is steadier than the
            accelerometer while the limb moves).

        Returns
        -------
        HeadingBlock
        """
        time_s = np.asarray(time_s, dtype=float)
        q = np.asarray(q, dtype=float)
        n = len(time_s)
        if q.shape != (n, self.S, 4):
            raise InputError(f"heading update: q must have shape ({n}, {self.S}, 4), got {q.shape}")
        if mag is not None:
            mag = np.asarray(mag, dtype=float)
            if mag.shape != (n, self.S, 3):
                raise InputError(f"heading update: mag must have shape ({n}, {self.S}, 3), got {mag.shape}")
        rate = self._rates(q, gyr)
        out_q = np.empty_like(q)
        flags = np.zeros((n, self.S), np.uint16)
        offs = np.zeros((n, self.S))
        reasons: list[list[str]] = [[] for _ in range(self.S)]
        i = 0
        while i < n:
            stop = min(n, i + self._next_boundary - self.n_seen)
            sl = slice(i, stop)
            # Gate with the state as it is: a sample's gate and contribution never depend on the split.
            qn, acc, rej = self._gate(q[sl], None if mag is None else mag[sl], rate[sl])
            self._pend.append((qn, np.zeros((stop - i, self.S, 3)) if mag is None else mag[sl], acc, rej))
            if self.constraints is not None:
                self.constraints.push(q[sl])
            self.n_seen = self.n_seen + (stop - i)
            closes = self.n_seen == self._next_boundary
            # Every sample but an epoch's last is corrected with the estimate from the epochs
            # before; the last one closes its epoch first and gets the new estimate (so the
            # very first sample is corrected with its own reading, and nothing from later).
            last = stop - 1 if closes else stop
            if last > i:
                part = slice(i, last)
                out_q[part], flags[part], offs[part] = self._apply(q[part], acc[: last - i], rej[: last - i])
                for j in range(self.S):
                    reasons[j].extend([self.sensors[j].reason] * (last - i))
            if closes:
                self._finish_epoch()
                k = slice(stop - 1, stop)
                out_q[k], flags[k], offs[k] = self._apply(q[k], acc[-1:], rej[-1:])
                for j in range(self.S):
                    reasons[j].append(self.sensors[j].reason)
            i = stop
        self._spans.feed(time_s, (flags & (F.NO_EVIDENCE | F.HELD)) != 0, reasons)
        return HeadingBlock(time_s, out_q, self.frame, flags, offs)

    @property
    def offsets_rad(self) -> Array:
        """Correction each sensor gets now (0 without trusted evidence, the held one if any)."""
        return np.array([s.delta if (s.trusted or s.ever_trusted) else 0.0 for s in self.sensors])

    def report(self) -> HeadingReport:
        """Warnings so far and the current estimate, for logs, reports and dashboards."""
        rep = HeadingReport(self.config.method, self.frame)
        for j, s in enumerate(self.sensors):
            st = self.fields[j]
            rep.offsets_deg[s.name] = math.degrees(s.delta) if (s.ever_trusted or j == self.ref) else float("nan")
            rep.accepted_fraction[s.name] = st.accepted_total / st.seen_total if st.seen_total else 0.0
            d: dict[str, Any] = {"trusted": bool(s.trusted or j == self.ref), "offset_sd_deg": math.degrees(s.delta_sd)}
            if st.M is not None:
                d.update(field_strength=float(np.linalg.norm(st.M)), dip_deg=math.degrees(dip_rad(st.M)),
                         hard_iron=[float(x) for x in st.b])
            rep.details[s.name] = d
        if self.constraints is not None:
            rep.details["constraints"] = self.constraints.summary()
        rep.details["events"] = list(self._events)
        rep.warnings = self._spans.warnings()
        return rep

    # ------------------------------------------------------------------ internals

    def _rates(self, q: Array, gyr: Array | None) -> Array:
        """``|ω|`` per sample and sensor: the gyroscope's, else from the previous orientation.

        The previous orientation of a block's first sample is the last one of the block
        before (kept in the state, gaps included), so the rates do not depend on the split.
        """
        if gyr is not None:
            return np.linalg.norm(np.asarray(gyr, dtype=float), axis=-1)
        out = np.zeros(q.shape[:2])
        if len(q) == 0:
            return out
        for j, s in enumerate(self.sensors):
            first = s.last_q if s.last_q is not None else q[0, j]
            prev = np.concatenate([first[None], q[:-1, j]], axis=0)
            d = multiply(conjugate(prev), q[:, j])
            out[:, j] = 2.0 * np.arctan2(np.linalg.norm(d[:, 1:], axis=-1), np.abs(d[:, 0])) * self.rate_hz
            s.last_q = q[-1, j].copy()
        return out

    def _gate(self, q: Array, mag: Array | None, rate: Array) -> tuple[Array, NDArray[np.bool_], NDArray[np.bool_]]:
        """Orientations with gaps as identity, and the accepted / rejected magnetometer masks of a piece.

        Vectorised over samples and sensors (one frame at a time is the live case): every
        operation is elementwise, so a sample's result does not depend on its block.
        """
        fin_q = np.isfinite(q).all(axis=-1)
        qn = np.where(fin_q[..., None], q, _IDENTITY)
        n = len(q)
        acc = np.zeros((n, self.S), bool)
        rej = np.zeros((n, self.S), bool)
        if mag is None or not self.config.uses_magnetometer:
            return qn, acc, rej
        fin_m = np.isfinite(mag).all(axis=-1)
        m = np.where(fin_m[..., None], mag, 0.0)
        valid = fin_q & fin_m & (np.einsum("nsi,nsi->ns", m, m) > 0) & ~(rate > self.config.max_rate_rad_s)
        if not valid.any():
            return qn, acc, rej
        have, B, M = self._model
        if have.any():
            e = rotate(qn, m - B) - M
            res2 = np.einsum("nsi,nsi->ns", e, e)
            lim = (self.config.gate ** 2) * np.einsum("si,si->s", M, M)
            acc = valid & (~have | (res2 < lim))
        else:
            acc = valid.copy()
        rej = valid & ~acc
        return qn, acc, rej

    def _apply(self, q: Array, acc: NDArray[np.bool_], rej: NDArray[np.bool_]) -> tuple[Array, NDArray[np.uint16], Array]:
        n = len(q)
        flags = np.zeros((n, self.S), np.uint16)
        flags[acc] |= np.uint16(F.MAG_ACCEPTED)
        flags[rej] |= np.uint16(F.MAG_REJECTED)
        d = np.zeros(self.S)
        col = np.zeros(self.S, np.uint16)
        blank = np.zeros(self.S, bool)
        for j, s in enumerate(self.sensors):
            if j == self.ref:
                col[j] = F.REFERENCE
                continue
            if s.trusted:
                d[j], f = s.delta, F.CORRECTED
            elif s.ever_trusted:
                d[j], f = s.delta, F.HELD
            else:
                f = F.NO_EVIDENCE
                blank[j] = self.config.unresolved == "gap"
            if s.inconsistent:
                f |= F.FIELD_INCONSISTENT
            if self.constraints is not None and self.constraints.contributes(j):
                f |= F.CONSTRAINT
            col[j] = f
        flags |= col[None, :]
        turn = d != 0.0
        if turn.any():
            rz = np.zeros((self.S, 4))
            rz[:, 0] = np.cos(0.5 * d)
            rz[:, 3] = np.sin(0.5 * d)
            out = np.where(turn[None, :, None], multiply(rz[None], q), q)
        else:
            out = q.copy()
        if blank.any():
            out[:, blank] = np.nan
        offs = np.broadcast_to(d, (n, self.S)).copy()
        gap = ~np.isfinite(q).all(axis=-1)
        flags[gap] |= np.uint16(F.GAP)
        offs[gap] = 0.0
        return out, flags, offs

    def _advance_boundary(self) -> None:
        nb = self._next_boundary
        self._next_boundary = 2 * nb if 2 * nb < self.K else (nb // self.K + 1) * self.K

    def _finish_epoch(self) -> None:
        R = as_matrix(np.concatenate([p[0] for p in self._pend]))
        m = np.nan_to_num(np.concatenate([p[1] for p in self._pend]))
        acc = np.concatenate([p[2] for p in self._pend])
        rej = np.concatenate([p[3] for p in self._pend])
        self._pend = []
        n_ep = len(R)
        cfg = self.config
        alpha = 1.0 if math.isinf(cfg.tau_s) else math.exp(-n_ep / (cfg.tau_s * self.rate_hz))
        t_now = self.n_seen / self.rate_hz
        if cfg.uses_magnetometer:
            # First each sensor's weights (the gate, a restart), then the normal equations of
            # every sensor in one call (an epoch's cost is mostly small numpy calls per sensor).
            weights = np.zeros(acc.shape)
            active = []
            for j in range(self.S):
                st, s = self.fields[j], self.sensors[j]
                valid = acc[:, j] | rej[:, j]
                st.seen_total += int(valid.sum())
                if not valid.any():
                    continue
                active.append(j)
                if alpha != 1.0:
                    st.N *= alpha
                    st.g *= alpha
                    st.count *= alpha
                    st.yy *= alpha
                w_acc = acc[:, j]
                # Consecutive rejections (valid samples only) decide re-acquisition.
                idx = np.flatnonzero(valid)
                last_acc = np.flatnonzero(w_acc)
                if last_acc.size:
                    st.rejected_run = int(np.sum(idx > last_acc[-1]))
                else:
                    st.rejected_run += int(valid.sum())
                # Restart only a young model (less accepted data than the run of rejections: it
                # locked onto a disturbance at the start); an established one keeps rejecting:
                # a long disturbance must not become the field, least of all one that only
                # turns the field's heading.
                if st.M is not None and st.rejected_run >= self.reacquire_n and st.accepted_total < self.reacquire_n:
                    self._events.append(f"{t_now:.2f} s: {s.name}: field model restarted after {st.rejected_run / self.rate_hz:.1f} s of rejected readings")
                    st.reset_data()
                    st.rejected_run = 0
                    w_acc = valid
                weights[:, j] = w_acc
            if active:
                dN, dg, dW, dyy = normal_equations_many(R, m, weights)
            for j in active:
                st, s = self.fields[j], self.sensors[j]
                st.N += dN[j]
                st.g += dg[j]
                st.count += float(dW[j])
                st.yy += float(dyy[j])
                st.accepted_total += int(dW[j])
                if st.count > 0:
                    st.b, st.M = solve_field(st.N, st.g, s.prior_info, s.prior_b, cfg.hard_iron == "estimate")
        self._refresh_model()
        self._update_offsets(t_now)
        if self.constraints is not None:
            self.constraints.epoch(self, t_now)
        self._advance_boundary()

    def _refresh_model(self) -> None:
        """The gate's view of the field models, as arrays over the sensors."""
        have = np.array([st.M is not None for st in self.fields])
        B = np.stack([st.b if st.M is not None else np.zeros(3) for st in self.fields])
        M = np.stack([st.M if st.M is not None else np.zeros(3) for st in self.fields])
        self._model = (have, B, M)

    def _field_check(self, j: int) -> str:
        """Empty if sensor j's field agrees with the reference sensor's; else why not.

        Both sensors sit in the same room, so their field strengths and dips should agree
        up to what differs between the two magnetometers; the calibration session (the
        prior) tells that difference, without a prior it is taken as none. The reference
        itself is checked against its own session field.
        """
        cfg = self.config
        s = self.sensors[j]
        M = self.fields[j].M
        strength, dip = float(np.linalg.norm(M)), dip_rad(M)
        rs = self.sensors[self.ref]
        if j == self.ref:
            if s.prior_strength is None:
                return ""
            ratio, ddip, what = strength / s.prior_strength, dip - s.prior_dip, "its calibration-session field"
        else:
            Mr = self.fields[self.ref].M
            ratio = strength / float(np.linalg.norm(Mr))
            ddip = dip - dip_rad(Mr)
            if s.prior_strength is not None and rs.prior_strength is not None:
                ratio /= s.prior_strength / rs.prior_strength
                ddip -= s.prior_dip - rs.prior_dip
                what = f"the {self.reference} sensor's (as in the calibration session)"
            else:
                what = f"the {self.reference} sensor's"
        if abs(ratio - 1) > cfg.field_tolerance or math.degrees(abs(ddip)) > cfg.dip_tolerance_deg:
            return (f"magnetic field strength {ratio:.2f}x {what}, dip {math.degrees(ddip):+.0f}° from it "
                    "(iron nearby or a disturbance)")
        return ""

    def _update_offsets(self, t_now: float) -> None:
        cfg = self.config
        if not cfg.uses_magnetometer:
            for j, s in enumerate(self.sensors):
                if j != self.ref and not s.ever_trusted:
                    s.reason = "no magnetometer evidence configured (method without magnetometer)"
            return
        ref_st, ref_s = self.fields[self.ref], self.sensors[self.ref]
        ref_why = ""
        if ref_st.M is None or ref_st.count < self.min_count:
            ref_why = f"the reference sensor {self.reference} has too little accepted magnetometer data"
        else:
            ref_why = self._field_check(self.ref)
            if ref_why:
                ref_why = f"the reference sensor {self.reference}: {ref_why}"
        ref_s.inconsistent = bool(ref_why) and ref_st.M is not None
        sd_r: float | None = None  # the reference's heading SD: the same for every sensor, computed once
        for j, (st, s) in enumerate(zip(self.fields, self.sensors)):
            if j == self.ref:
                continue
            why = ""
            s.inconsistent = False
            if st.seen_total == 0:
                why = "no magnetometer data"
            elif st.M is None or st.count < self.min_count:
                why = "too few magnetometer readings accepted (disturbance or fast motion)"
            elif ref_st.M is None:
                why = ref_why  # nothing to compare the field with yet
            else:
                why = self._field_check(j)
                s.inconsistent = bool(why)
            why = why or ref_why
            if why:
                s.trusted = False
                s.reason = why + (f"; correction held at {math.degrees(s.delta):+.1f}°" if s.ever_trusted else
                                  ("; orientation left in the sensor's own frame" if cfg.unresolved == "raw" else "; no orientation output"))
                continue
            noise = self._noise_sd(j)
            s.delta = _wrap(heading_rad(ref_st.M) - heading_rad(st.M))
            sd_j = heading_sd_rad(st.N, s.prior_info, st.M, noise, cfg.hard_iron == "estimate")
            if sd_r is None:
                sd_r = heading_sd_rad(ref_st.N, ref_s.prior_info, ref_st.M, self._noise_sd(self.ref),
                                      cfg.hard_iron == "estimate")
            s.delta_sd = math.hypot(sd_j, sd_r)
            s.trusted = s.ever_trusted = True
            s.reason = ""

    def _noise_sd(self, j: int) -> float:
        """Per-component SD of the field model's residual (floor 1 % of the field)."""
        st = self.fields[j]
        if st.count < 2 or st.M is None:
            return float("inf")
        th = np.concatenate([st.b, st.M])
        rss = st.yy - 2 * th @ st.g + th @ st.N @ th  # Σ w |y - Jθ|² from the sums
        var = max(rss, 0.0) / (3 * max(st.count - 2, 1.0))
        return max(math.sqrt(var), 0.01 * float(np.linalg.norm(st.M)))


@dataclass
class HeadingResult:
    """Output of :func:`estimate_headings` over one recording.

    Attributes
    ----------
    recording : Recording
        The input with ``quat`` = ``q_common_TRF``, ``source["ecs"]`` = the frame tag and
        ``source["heading"]`` = the report as a dict.
    flags : numpy.ndarray of uint16, shape (N, S)
    offset_rad : numpy.ndarray, shape (N, S)
    report : HeadingReport
    """

    recording: Recording
    flags: NDArray[np.uint16]
    offset_rad: Array
    report: HeadingReport


def _segments_of(recording: Recording, suit: Any) -> list[str | None]:
    cols = suit.match(recording)
    segs: list[str | None] = [None] * len(recording.sensor_ids)
    for seg, j in cols.items():
        segs[j] = seg
    return segs


def estimate_headings(
    recording: Recording,
    suit: Any,
    config: HeadingConfig | None = None,
    prior: MagnetometerPrior | None = None,
    constraints: Any = None,
) -> HeadingResult:
    """Bring every sensor of a recording into the reference sensor's earth frame (batch).

    Exactly :meth:`HeadingEstimator.update` over the whole recording: the online result.

    Parameters
    ----------
    recording : Recording
        ``quat`` = each fusion's ``q_ECS_TRF``; ``mag`` for the magnetometer method.
    suit : Suit
        Maps columns to segments; its ``heading`` configuration is the default.
    config : HeadingConfig, optional
    prior : MagnetometerPrior, optional
    constraints : JointConstraints, optional

    Returns
    -------
    HeadingResult
    """
    cfg = config if config is not None else config_of(suit)
    if cfg.method == "none":
        rec = replace(recording, source=dict(recording.source))
        flags = np.where(recording.valid, 0, int(F.GAP)).astype(np.uint16)
        return HeadingResult(rec, flags, np.zeros(recording.valid.shape), HeadingReport("none", str(recording.source.get("ecs", ""))))
    if cfg.uses_magnetometer and recording.mag is None:
        raise InputError(
            f"{recording.source.get('path', 'recording')}: heading method {cfg.method!r} needs magnetometer data ('mag'); "
            "export it with the orientations, or set [heading] method = \"constraints\" or \"none\""
        )
    segs = _segments_of(recording, suit)
    est = HeadingEstimator(segs, recording.rate_hz, cfg, reference=cfg.reference or suit.vcs_segment, prior=prior,
                           constraints=None if constraints is None else constraints.for_recording(segs, recording.rate_hz, cfg))
    blk = est.update(recording.time_s, recording.quat, recording.mag, recording.gyr)
    rep = est.report()
    return HeadingResult(_in_common_frame(recording, blk.q, rep, cfg, suit), blk.flags, blk.offset_rad, rep)


def _in_common_frame(recording: Recording, q: Array, rep: HeadingReport, cfg: HeadingConfig, suit: Any) -> Recording:
    """The recording with corrected orientations, tagged with the stage's frame and report.

    ``earth`` names the frame: the reference sensor's fusion frame, ``"common:<segment>"``
    (online, offline and constraint estimates are estimates of that one frame)."""
    source = dict(recording.source)
    source["ecs_fusion"] = source.get("ecs")
    source["ecs"] = rep.frame
    source["heading"] = rep.to_dict()
    return replace(recording, quat=q, source=source, earth=EarthFrame(rep.frame, getattr(suit, "ecs", "ENU")))


def estimate_headings_offline(
    recording: Recording,
    suit: Any,
    config: HeadingConfig | None = None,
    prior: MagnetometerPrior | None = None,
    iterations: int = 4,
) -> HeadingResult:
    """Whole-recording (non-causal) variant: one constant offset per sensor from all its data.

    The same field model, gate, consistency check and flags as the online estimator, but
    fitted to every sample of the recording at once (gate and refit ``iterations`` times),
    so the first seconds get the offset the whole recording supports. Kept for
    comparison (docs/validation.md, "online vs offline"); constraints are not used.

    Parameters and returns as :func:`estimate_headings`.
    """
    cfg = config if config is not None else config_of(suit)
    if cfg.method == "none" or not cfg.uses_magnetometer:
        return estimate_headings(recording, suit, cfg, prior)
    if recording.mag is None:
        raise InputError(f"{recording.source.get('path', 'recording')}: heading method {cfg.method!r} needs magnetometer data ('mag')")
    segs = _segments_of(recording, suit)
    # A throw-away online estimator holds the per-sensor priors, names and checks.
    est = HeadingEstimator(segs, recording.rate_hz, cfg, reference=cfg.reference or suit.vcs_segment, prior=prior)
    q, mag = recording.quat, recording.mag
    rate = est._rates(q, recording.gyr)
    qn, acc0, rej0 = est._gate(q, mag, rate)
    R = as_matrix(qn)
    valid = acc0 | rej0
    m = np.nan_to_num(mag)
    acc = np.zeros_like(valid)
    for j in range(est.S):
        st, s = est.fields[j], est.sensors[j]
        w = valid[:, j].astype(float)
        st.seen_total = int(valid[:, j].sum())
        if not w.any():
            continue
        for _ in range(iterations):
            N, g, W, yy = normal_equations(R[:, j], m[:, j], w)
            if W == 0:
                break
            st.b, st.M = solve_field(N, g, s.prior_info, s.prior_b, cfg.hard_iron == "estimate")
            w = (valid[:, j] & (field_residual(R[:, j], m[:, j], st.b, st.M) < cfg.gate * np.linalg.norm(st.M))).astype(float)
        st.N, st.g, st.count, st.yy = normal_equations(R[:, j], m[:, j], w)
        st.accepted_total = int(st.count)
        acc[:, j] = w > 0
    est._update_offsets(recording.time_s[-1] if recording.n_samples else 0.0)
    rej = valid & ~acc
    out, flags, offs = est._apply(q, acc, rej)
    reasons = [[s.reason] * recording.n_samples for s in est.sensors]
    est._spans.feed(recording.time_s, (flags & (F.NO_EVIDENCE | F.HELD)) != 0, reasons)
    rep = est.report()
    rep.method = cfg.method + " (offline)"
    return HeadingResult(_in_common_frame(recording, out, rep, cfg, suit), flags, offs, rep)
