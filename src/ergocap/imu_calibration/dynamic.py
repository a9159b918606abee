"""Dynamic pendulum calibration of accelerometer and gyroscope (thesis 1.6, Eq. 11, 14-16).

The IMU is fixed at distance L from the pivot in three mountings, each aligning one
gyroscope axis with the pendulum axis. The identified pendulum model gives θ, ω, ω̇ at
every IMU sample, hence the reference angular velocity and specific force in the
pendulum frame PND (see :mod:`.pendulum`)::

    p_g = R_err,i R_nom,i (ω, 0, 0)                                          (Eq. 15)
    p_a = R_err,i R_nom,i (0, -g sin θ - L ω̇, -g cos θ - L ω²)               (Eq. 16)

``R_nom,i`` (the thesis's ``R_p^t``) is the nominal mounting; ``R_err,i = Rx(ξ) Ry(β)
Rz(γ)`` (Eq. 14, the thesis's ``R_t^s``) its unknown error. The fit follows the thesis:

1. the mounting angles (ξ, β, γ) of each mounting with the sensor parameters held at
   the first guess (the 6-position calibration);
2. the 9 + 9 sensor parameters (scale, bias, non-orthogonality of each instrument)
   by trust-region-reflective least squares on Eq. 11 with the angles held;
3. (``refine=True``, the default) all 27 unknowns together, because step 1 sees the
   first guess's zero non-orthogonality as a mounting rotation and would otherwise
   leave that error in the angles.

The standard uncertainties add two parts: the Jacobian of the last step
(``s² (JᵀJ)⁻¹`` of the instrument-weighted residuals: the IMU noise) and the error of the
reference, i.e. of the identified pendulum (ρ, η, z_g) and of each mounting's fitted
release time, which every sample shares; the latter is propagated linearly,
``G Σ_ψ Gᵀ`` with ``G = (JᵀJ)⁻¹ Jᵀ ∂r/∂ψ``.

Residuals are in physical units, each instrument weighted by the RMS of its own
residual after step 2 so that neither dominates by its unit.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from ..io.recording import InputError, Recording
from ..rotations import as_matrix, from_euler
from .artifact import ImuCalibration, InstrumentCalibration
from .error_model import SensorErrorModel, T_matrix
from .pendulum import PendulumParams, encoder_angles, motion_sensitivities, simulate_motion
from .pendulum_identify import fit_release_time, release_time
from .session import check_clipping, check_finite

__all__ = [
    "NOMINAL_MOUNTINGS", "mounting_error_matrix", "reference_signals", "PendulumTrial", "SimulatedTrial",
    "simulate_trial", "six_position_guess", "DynamicCalibrationResult", "calibrate_pendulum",
    "INT16_MAX", "THESIS_GYROSCOPE", "THESIS_ACCELEROMETER", "simulate_static_session", "static_first_guess",
]

Array = NDArray[np.float64]
INT16_MAX = 32767

#: ``R_nom`` (v_sensor = R_nom @ v_PND) that puts gyroscope axis x, y, z on the pendulum
#: axis x_PND. Rows are the sensor axes in PND; all three are proper rotations.
NOMINAL_MOUNTINGS: dict[str, Array] = {
    "x": np.eye(3),
    "y": np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
    "z": np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]),
}

#: Thesis Table 4 (mean values) as a plausible simulated truth: 16-bit counts per rad/s
#: and per m/s², biases in counts.
THESIS_GYROSCOPE = dict(scale=[487.0, 483.0, 465.0], bias=[14.0, 1.0, -6.0], theta_yz=-7e-5, theta_zy=4e-4,
                        theta_zx=8e-4)
THESIS_ACCELEROMETER = dict(scale=[470.0, 431.0, 433.0], bias=[211.0, 299.0, 15.0], theta_yz=3e-2,
                            theta_zy=-5e-2, theta_zx=1e-2)


def mounting_error_matrix(xi_beta_gamma_rad: ArrayLike) -> Array:
    """``R_err = Rx(ξ) Ry(β) Rz(γ)`` of Eq. 14 (intrinsic XYZ)."""
    return as_matrix(from_euler("XYZ", np.asarray(xi_beta_gamma_rad, dtype=float)))


def reference_signals(theta: ArrayLike, omega: ArrayLike, omega_dot: ArrayLike, imu_distance_m: float,
                      g_m_s2: float = 9.81) -> tuple[Array, Array]:
    """Angular velocity and specific force of the IMU in the pendulum frame PND (Eq. 15-16 without R).

    Returns
    -------
    gyr_PND, acc_PND : numpy.ndarray, shape (N, 3)
        rad/s and m/s².
    """
    th, w, wd = (np.asarray(a, dtype=float) for a in (theta, omega, omega_dot))
    z = np.zeros_like(th)
    L = imu_distance_m
    gyr = np.stack([w, z, z], axis=-1)
    acc = np.stack([z, -g_m_s2 * np.sin(th) - L * wd, -g_m_s2 * np.cos(th) - L * w * w], axis=-1)
    return gyr, acc


@dataclass
class PendulumTrial:
    """One mounting's recording.

    Attributes
    ----------
    axis : {"x", "y", "z"}
        Gyroscope axis nominally on the pendulum axis (:data:`NOMINAL_MOUNTINGS`).
    time_s : numpy.ndarray, shape (N,)
    acc_raw, gyr_raw : numpy.ndarray, shape (N, 3)
        Raw counts.
    angle_rad : numpy.ndarray, shape (N,), optional
        Encoder angle on the same clock (gives the release instant).
    release_s : float, optional
        Release instant, if known; otherwise from ``angle_rad``, else ``time_s[0]``.
    where : str
        Name for error messages.
    first_line : int, optional
        File line of the first sample.
    """

    axis: str
    time_s: Array
    acc_raw: Array
    gyr_raw: Array
    angle_rad: Array | None = None
    release_s: float | None = None
    where: str = "trial"
    first_line: int | None = None

    def __post_init__(self) -> None:
        if self.axis not in NOMINAL_MOUNTINGS:
            raise InputError(f"{self.where}: mounting axis must be x, y or z, got {self.axis!r}")
        self.time_s = np.asarray(self.time_s, dtype=float)
        self.acc_raw = np.asarray(self.acc_raw, dtype=float)
        self.gyr_raw = np.asarray(self.gyr_raw, dtype=float)
        n = self.time_s.size
        for name, a in (("acc", self.acc_raw), ("gyr", self.gyr_raw)):
            if a.shape != (n, 3):
                raise InputError(f"{self.where}: {name} must have shape ({n}, 3), got {a.shape}")
        check_finite(self.time_s[:, None], self.where, "time_s", self.first_line)
        check_finite(self.acc_raw, self.where, "acc", self.first_line)
        check_finite(self.gyr_raw, self.where, "gyr", self.first_line)
        if self.angle_rad is not None:
            self.angle_rad = np.asarray(self.angle_rad, dtype=float)
            check_finite(self.angle_rad[:, None], self.where, "angle_rad", self.first_line)


@dataclass
class SimulatedTrial:
    """A simulated mounting: the trial and its truth."""

    trial: PendulumTrial
    mounting_error_rad: Array
    theta_rad: Array
    omega_rad_s: Array


def simulate_trial(
    axis: str,
    params: PendulumParams,
    accelerometer: SensorErrorModel,
    gyroscope: SensorErrorModel,
    mounting_error_rad: ArrayLike = (0.0, 0.0, 0.0),
    imu_distance_m: float = 0.296,
    duration_s: float = 20.0,
    rate_hz: float = 100.0,
    lead_in_s: float = 1.0,
    initial_angle_rad: float = math.pi / 2,
    acc_noise_raw: float = 4.0,
    gyr_noise_raw: float = 2.0,
    encoder_counts_per_rev: int = 4096,
    encoder_noise_rad: float = 0.0,
    rng: np.random.Generator | None = None,
) -> SimulatedTrial:
    """Encoder angles and 16-bit raw IMU signals of a free swing released at rest.

    The pendulum is held at ``initial_angle_rad`` for ``lead_in_s``, then released. The
    true specific force and angular velocity (Eq. 15-16 with the true mounting) are
    mapped to raw counts by the sensors' error models (Eq. 4), white noise is added and
    the result is rounded and clipped to int16.

    Parameters
    ----------
    axis : {"x", "y", "z"}
    params : PendulumParams
        The true pendulum.
    accelerometer, gyroscope : SensorErrorModel
        The true sensor errors (physical units m/s² and rad/s).
    mounting_error_rad : array_like, shape (3,)
        True (ξ, β, γ).
    rng : numpy.random.Generator, optional

    Returns
    -------
    SimulatedTrial
    """
    rng = rng or np.random.default_rng()
    dt = 1.0 / rate_hz
    t = np.arange(int(round((lead_in_s + duration_s) * rate_hz))) * dt
    free = t >= lead_in_s
    th = np.full(t.size, initial_angle_rad)
    w = np.zeros(t.size)
    wd = np.zeros(t.size)
    m = simulate_motion(params, np.concatenate([[lead_in_s], t[free][t[free] > lead_in_s]]), initial_angle_rad)
    sl = np.flatnonzero(free)
    th[sl], w[sl], wd[sl] = m.theta_rad[-sl.size:], m.omega_rad_s[-sl.size:], m.omega_dot_rad_s2[-sl.size:]
    gP, aP = reference_signals(th, w, wd, imu_distance_m, params.g_m_s2)
    R = mounting_error_matrix(mounting_error_rad) @ NOMINAL_MOUNTINGS[axis]
    g_raw = gyroscope.raw_from_physical(gP @ R.T) + rng.normal(0, gyr_noise_raw, gP.shape)
    a_raw = accelerometer.raw_from_physical(aP @ R.T) + rng.normal(0, acc_noise_raw, aP.shape)
    q = lambda x: np.clip(np.round(x), -INT16_MAX - 1, INT16_MAX)  # noqa: E731 - a 16-bit ADC
    enc = encoder_angles(th, encoder_counts_per_rev, encoder_noise_rad, rng)
    trial = PendulumTrial(axis, t, q(a_raw), q(g_raw), angle_rad=enc, where=f"simulated mounting {axis}")
    return SimulatedTrial(trial, np.asarray(mounting_error_rad, float), th, w)


def six_position_guess(up_raw: ArrayLike, down_raw: ArrayLike, g_m_s2: float = 9.81) -> SensorErrorModel:
    """Accelerometer first guess of Eq. 12-13 from the mean raw readings of the six poses.

    Parameters
    ----------
    up_raw, down_raw : array_like, shape (3, 3)
        Row i: mean raw reading with axis i up (resp. down).

    Returns
    -------
    SensorErrorModel
        ``k_i = (up_i - down_i) / 2g``, ``b_i = (up_i + down_i) / 2``, angles zero.
    """
    up, dn = np.asarray(up_raw, float), np.asarray(down_raw, float)
    k = (np.diag(up) - np.diag(dn)) / (2 * g_m_s2)
    b = (np.diag(up) + np.diag(dn)) / 2
    return SensorErrorModel(scale=k, bias=b, unit="m/s^2", raw_unit="LSB")


def simulate_static_session(
    accelerometer: SensorErrorModel,
    gyroscope: SensorErrorModel,
    rate_hz: float = 100.0,
    pose_s: float = 3.0,
    rotation_s: float = 4.0,
    acc_noise_raw: float = 4.0,
    gyr_noise_raw: float = 2.0,
    g_m_s2: float = 9.81,
    rng: np.random.Generator | None = None,
) -> tuple[Recording, dict[str, tuple[int, int]]]:
    """A raw 16-bit 6-position + 3-rotation session (the input of ``calibrate_static``) with known errors.

    Six still poses (each axis up, then down) and one 360° turn about each axis, with a
    smooth speed profile, 0.5 s still before and after it; white noise, rounded to counts.

    Parameters
    ----------
    accelerometer, gyroscope : SensorErrorModel
        True sensor errors (physical units m/s² and rad/s, raw counts).
    rate_hz, pose_s, rotation_s : float
    acc_noise_raw, gyr_noise_raw : float
        Noise standard deviations in counts.
    g_m_s2 : float
    rng : numpy.random.Generator, optional

    Returns
    -------
    recording : Recording
        One sensor ``"imu"``, ``acc_unit = gyr_unit = "LSB"``.
    sections : dict of str to (int, int)
        The section list (``x_p`` … ``z_rot``), end exclusive.
    """
    rng = rng or np.random.default_rng()
    acc_p, gyr_p, sections = [], [], {}
    n0 = 0

    def add(name: str, a: Array, w: Array) -> None:
        nonlocal n0
        acc_p.append(a)
        gyr_p.append(w)
        if name:
            sections[name] = (n0, n0 + len(a))
        n0 += len(a)

    npose = int(round(pose_s * rate_hz))
    for i in range(3):
        for sign, tag in ((1.0, "p"), (-1.0, "a")):
            add(f"{'xyz'[i]}_{tag}", np.tile(sign * g_m_s2 * np.eye(3)[i], (npose, 1)), np.zeros((npose, 3)))
    nrot, nstill = int(round(rotation_s * rate_hz)), int(round(0.5 * rate_hz))
    tt = (np.arange(nrot) + 0.5) / rate_hz
    rate = 2 * np.pi / rotation_s * (1 - np.cos(2 * np.pi * tt / rotation_s))  # integrates to 2π
    phi = 2 * np.pi * (tt / rotation_s - np.sin(2 * np.pi * tt / rotation_s) / (2 * np.pi))
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        up = np.zeros((nrot, 3))
        # Start with axis k up; turning about +e_i by φ, gravity's reading rotates by -φ.
        up[:, k] = g_m_s2 * np.cos(phi)
        up[:, j] = g_m_s2 * np.sin(phi)
        w = np.zeros((nrot, 3))
        w[:, i] = rate
        still_a = np.tile(g_m_s2 * np.eye(3)[k], (nstill, 1))
        add(f"{'xyz'[i]}_rot", np.concatenate([still_a, up, still_a]),
            np.concatenate([np.zeros((nstill, 3)), w, np.zeros((nstill, 3))]))
    A, W = np.concatenate(acc_p), np.concatenate(gyr_p)
    q = lambda x: np.clip(np.round(x), -INT16_MAX - 1, INT16_MAX)  # noqa: E731 - a 16-bit ADC
    a_raw = q(accelerometer.raw_from_physical(A) + rng.normal(0, acc_noise_raw, A.shape))
    g_raw = q(gyroscope.raw_from_physical(W) + rng.normal(0, gyr_noise_raw, W.shape))
    n = len(A)
    rec = Recording(np.arange(n) / rate_hz, ("imu",), np.full((n, 1, 4), np.nan), rate_hz, acc=a_raw[:, None],
                    gyr=g_raw[:, None], source={"format": "simulated", "path": "simulated static session",
                                                "acc_unit": "LSB", "gyr_unit": "LSB"})
    return rec, sections


def static_first_guess(rec: Recording, sections: dict[str, tuple[int, int]] | None = None,
                       g_m_s2: float = 9.81) -> tuple[SensorErrorModel, SensorErrorModel]:
    """First guess of the pendulum calibration from a static session (``calibrate_static``, Eq. 12-13).

    The 6-position accelerometer and the static-bias + 3-rotation gyroscope are
    reduced to the thesis's parameters (scale, bias, non-orthogonality); their
    rotation part is dropped, since the pendulum fit estimates the mounting rotations.

    Raises
    ------
    InputError
        From ``calibrate_static``; or raw units other than counts (``LSB``), which the
        pendulum trials are in.
    """
    from .static import calibrate_static

    res = calibrate_static(rec, sections, g=g_m_s2)
    sid = next(iter(res.calibration.sensors))
    out = []
    for inst in ("accelerometer", "gyroscope"):
        m = res.calibration.model(sid, inst)
        if m.raw_unit not in ("LSB", ""):
            raise InputError(f"{rec.source.get('path', 'static session')}: the {inst} is in {m.raw_unit}, but the "
                             "pendulum calibration works on raw counts: give the static session in LSB")
        out.append(SensorErrorModel(scale=m.scale, bias=m.bias, theta_yz=m.theta_yz, theta_zy=m.theta_zy,
                                    theta_zx=m.theta_zx, unit=m.unit, raw_unit="LSB"))
    return out[0], out[1]


# --------------------------------------------------------------------------------------
# Calibration
# --------------------------------------------------------------------------------------
_NAMES = ("k_x", "k_y", "k_z", "b_x", "b_y", "b_z", "theta_yz", "theta_zy", "theta_zx")


def _pack(m: SensorErrorModel) -> Array:
    return np.concatenate([m.scale, m.bias, m.thetas])


def _unpack(x: Array, unit: str, u: Array | None = None) -> SensorErrorModel:
    return SensorErrorModel(scale=x[0:3], bias=x[3:6], theta_yz=x[6], theta_zy=x[7], theta_zx=x[8], unit=unit,
                            raw_unit="LSB", scale_u=None if u is None else u[0:3],
                            bias_u=None if u is None else u[3:6], theta_u=None if u is None else u[6:9])


def _physical(x: Array, raw: Array) -> Array:
    M = np.diag(1.0 / x[0:3]) @ T_matrix(x[6], x[7], x[8])
    return (raw - x[3:6]) @ M.T


@dataclass
class _Prepared:
    axis: str
    acc: Array
    gyr: Array
    ref_acc: Array  # PND
    ref_gyr: Array
    R_nom: Array
    # d ref / d (rho, eta, zg, t_r) in PND, shape (N, 3, 4)
    dref_acc: Array
    dref_gyr: Array
    release_s: float
    # conditional variance of the fitted release time and its sensitivity to (rho, eta, zg);
    # 0 and zeros when the release instant was given
    release_var_s2: float
    release_sens: Array


@dataclass
class DynamicCalibrationResult:
    """Result of :func:`calibrate_pendulum`.

    Attributes
    ----------
    accelerometer, gyroscope : SensorErrorModel
        With standard uncertainties (``scale_u``, ``bias_u``, ``theta_u``).
    mounting_error_rad : dict of str to numpy.ndarray
        Estimated (ξ, β, γ) per mounting axis.
    mounting_error_u_rad : dict of str to numpy.ndarray
    rms_acc_m_s2, rms_gyr_rad_s : float
        Residual RMS of Eq. 11 per instrument.
    stage2 : dict
        The thesis's two-stage estimate before the joint refinement (parameters and angles).
    fit_time_s : float
    n_samples : int
    release_s, release_u_s : dict of str to float
        Release instant per mounting (fitted on its encoder trace unless given) and its
        standard uncertainty (including the pendulum parameters' part).
    uncertainty_budget : dict
        Per instrument (``"accelerometer"``, ``"gyroscope"``), the standard
        uncertainties of the 9 parameters (order ``k_x..z, b_x..z, θyz, θzy, θzx``)
        from the IMU noise alone (``"noise"``) and from the reference, i.e. the
        identified pendulum and the release times (``"reference"``); the reported
        uncertainty is their root sum of squares.
    """

    accelerometer: SensorErrorModel
    gyroscope: SensorErrorModel
    mounting_error_rad: dict[str, Array]
    mounting_error_u_rad: dict[str, Array]
    rms_acc_m_s2: float
    rms_gyr_rad_s: float
    stage2: dict[str, Any] = field(default_factory=dict)
    fit_time_s: float = 0.0
    n_samples: int = 0
    release_s: dict[str, float] = field(default_factory=dict)
    release_u_s: dict[str, float] = field(default_factory=dict)
    uncertainty_budget: dict[str, dict[str, Array]] = field(default_factory=dict)

    def calibration(self, sensor_id: str = "imu", source: dict[str, Any] | None = None) -> ImuCalibration:
        """The result as an :class:`ImuCalibration` artifact (method ``"pendulum"``)."""
        q = {"rms_acc_m_s2": self.rms_acc_m_s2, "rms_gyr_rad_s": self.rms_gyr_rad_s,
             "mounting_error_deg": {k: np.degrees(v).tolist() for k, v in self.mounting_error_rad.items()},
             "mounting_error_u_deg": {k: np.degrees(v).tolist() for k, v in self.mounting_error_u_rad.items()},
             "n_samples": self.n_samples, "fit_time_s": self.fit_time_s,
             "release_s": self.release_s, "release_u_s": self.release_u_s,
             "uncertainty": "s²(JᵀJ)⁻¹ of the IMU residuals plus the identified pendulum's covariance "
                            "(rho, eta, zg) and the release times propagated through the fit's sensitivities"}
        src = source or {}
        return ImuCalibration(
            {sensor_id: {"accelerometer": InstrumentCalibration(self.accelerometer, "pendulum", src, q),
                         "gyroscope": InstrumentCalibration(self.gyroscope, "pendulum", src, q)}},
            sources=[{"method": "pendulum (thesis 1.6)"} | src])


def _prepare(trials: Sequence[PendulumTrial], params: PendulumParams, imu_distance_m: float,
             initial_angle_rad: float, window_s: float, full_scale: float) -> list[_Prepared]:
    axes = [tr.axis for tr in trials]
    if sorted(axes) != ["x", "y", "z"]:
        raise InputError(f"the pendulum calibration needs one trial per mounting axis x, y, z; got {axes}")
    # Refuse bad input of any trial before the (costlier) release-time fits and references.
    rough = {}
    for tr in trials:
        check_clipping(tr.acc_raw, tr.where, "acc", first_line=tr.first_line, full_scale=full_scale)
        check_clipping(tr.gyr_raw, tr.where, "gyr", first_line=tr.first_line, full_scale=full_scale)
        t = tr.time_s
        if tr.release_s is not None:
            t_r = float(tr.release_s)
        elif tr.angle_rad is not None:
            t_r = release_time(t, tr.angle_rad, _Cfg(params, initial_angle_rad), params.zg_m,  # type: ignore[arg-type]
                               tr.where)
        else:
            t_r = float(t[0])
        rough[tr.axis] = t_r
        after = (t > t_r) & (t <= t_r + window_s)
        if after.sum() < 50:
            raise InputError(f"{tr.where}: trace too short: {int(after.sum())} samples after the release at "
                             f"{t_r:.3f} s, need at least 50")
        before = t < t_r
        gyr_span = np.ptp(tr.gyr_raw[after] @ NOMINAL_MOUNTINGS[tr.axis][:, 0])
        if gyr_span < 20 * max(np.std(tr.gyr_raw[before], axis=0).max() if before.sum() > 5 else 1.0, 1.0):
            raise InputError(f"{tr.where}: the gyroscope axis {tr.axis} barely moves (span {gyr_span:.1f} counts): "
                             f"the pendulum never swings, or the trial is not mounted on axis {tr.axis}")
    out = []
    for tr in trials:
        t = tr.time_s
        var_r, sens_r = 0.0, np.zeros(3)
        if tr.release_s is not None:
            t_r = float(tr.release_s)
        elif tr.angle_rad is not None:
            # The release falls between samples; its error shifts every later reference
            # sample, so it is fitted on this trial's encoder trace (pendulum held at the
            # identified values) and its uncertainty is carried into the result.
            t_r0 = rough[tr.axis]
            sel = t <= t_r0 + window_s
            t_r, var_r, sens_r = fit_release_time(t[sel], tr.angle_rad[sel], params, initial_angle_rad, t_r0)
        else:
            t_r = float(t[0])
        keep = t <= t_r + window_s
        t, acc, gyr = t[keep], tr.acc_raw[keep], tr.gyr_raw[keep]
        after = t > t_r
        if after.sum() < 50:
            raise InputError(f"{tr.where}: trace too short: {int(after.sum())} samples after the release at "
                             f"{t_r:.3f} s, need at least 50")
        ms = motion_sensitivities(params, t, t_r, initial_angle_rad)
        th, w, wd = ms.theta, ms.omega, ms.omega_dot
        if np.ptp(th) < 0.1:  # pragma: no cover - guarded by the model
            raise InputError(f"{tr.where}: the pendulum never swings")
        gP, aP = reference_signals(th, w, wd, imu_distance_m, params.g_m_s2)
        L, g = imu_distance_m, params.g_m_s2
        dg = np.zeros((t.size, 3, 4))
        dg[:, 0] = ms.d_omega
        da = np.zeros((t.size, 3, 4))
        da[:, 1] = -g * np.cos(th)[:, None] * ms.d_theta - L * ms.d_omega_dot
        da[:, 2] = g * np.sin(th)[:, None] * ms.d_theta - 2 * L * w[:, None] * ms.d_omega
        # ω̇ steps from 0 to its free-fall value at the release, which falls between
        # samples: the samples next to it have no trustworthy reference.
        dt = float(np.median(np.diff(t)))
        ok = np.abs(t - t_r) > 1.5 * dt
        acc, gyr, aP, gP, after, da, dg = acc[ok], gyr[ok], aP[ok], gP[ok], after[ok], da[ok], dg[ok]
        gyr_span = np.ptp(gyr[after] @ NOMINAL_MOUNTINGS[tr.axis][:, 0])
        if gyr_span < 20 * max(np.std(gyr[~after], axis=0).max() if (~after).sum() > 5 else 1.0, 1.0):
            raise InputError(f"{tr.where}: the gyroscope axis {tr.axis} barely moves (span {gyr_span:.1f} counts): "
                             f"the pendulum never swings, or the trial is not mounted on axis {tr.axis}")
        out.append(_Prepared(tr.axis, acc, gyr, aP, gP, NOMINAL_MOUNTINGS[tr.axis], da, dg, t_r, var_r,
                             np.asarray(sens_r, float)))
    return sorted(out, key=lambda p: p.axis)


@dataclass
class _Cfg:
    """The few config fields :func:`release_time` reads, from PendulumParams."""

    params: PendulumParams
    initial_angle_rad: float

    @property
    def mass_kg(self) -> float:
        return self.params.mass_kg

    @property
    def g_m_s2(self) -> float:
        return self.params.g_m_s2

    @property
    def inertia_kgm2(self) -> float:
        return self.params.inertia_kgm2


def _residual(prep: list[_Prepared], xa: Array, xg: Array, angles: Array, wa: float, wg: float,
              use: str = "both") -> Array:
    out = []
    ha = [_physical(xa, p.acc) for p in prep] if use in ("both", "acc") else None
    hg = [_physical(xg, p.gyr) for p in prep] if use in ("both", "gyr") else None
    for i, p in enumerate(prep):
        R = mounting_error_matrix(angles[3 * i: 3 * i + 3]) @ p.R_nom
        if ha is not None:
            out.append(((ha[i] - p.ref_acc @ R.T) / wa).ravel())
        if hg is not None:
            out.append(((hg[i] - p.ref_gyr @ R.T) / wg).ravel())
    return np.concatenate(out)


def _first_guess_from_data(prep: list[_Prepared], instrument: str) -> SensorErrorModel:
    """Per-axis regression ``raw_i = k_i ref_i + b_i`` over the mountings that excite axis i."""
    k, b = np.zeros(3), np.zeros(3)
    for i in range(3):
        xs, ys = [], []
        for p in prep:
            ref = (p.ref_acc if instrument == "acc" else p.ref_gyr) @ p.R_nom.T
            raw = p.acc if instrument == "acc" else p.gyr
            xs.append(ref[:, i])
            ys.append(raw[:, i])
        x, y = np.concatenate(xs), np.concatenate(ys)
        A = np.stack([x, np.ones_like(x)], axis=1)
        (k[i], b[i]), *_ = np.linalg.lstsq(A, y, rcond=None)
    return SensorErrorModel(scale=k, bias=b, unit="m/s^2" if instrument == "acc" else "rad/s", raw_unit="LSB")


def calibrate_pendulum(
    trials: Sequence[PendulumTrial],
    params: PendulumParams,
    imu_distance_m: float,
    initial_angle_rad: float = math.pi / 2,
    accelerometer_guess: SensorErrorModel | None = None,
    gyroscope_guess: SensorErrorModel | None = None,
    window_s: float = 20.0,
    refine: bool = True,
    full_scale: float = INT16_MAX,
    pendulum_cov: ArrayLike | None = None,
) -> DynamicCalibrationResult:
    """Dynamic calibration of accelerometer and gyroscope from three pendulum mountings.

    Parameters
    ----------
    trials : sequence of PendulumTrial
        One per mounting axis x, y, z; raw 16-bit counts.
    params : PendulumParams
        The identified pendulum (:func:`~ergocap.imu_calibration.pendulum_identify.identify_pendulum`).
    imu_distance_m : float
        Pivot-to-IMU distance L.
    initial_angle_rad : float
        Release angle.
    accelerometer_guess, gyroscope_guess : SensorErrorModel, optional
        First guess (the 6-position calibration; Eq. 12-13, angles zero). When absent, a
        per-axis regression of the raw counts on the nominal references is used.
    window_s : float
        Seconds after the release used (the thesis's "first 20 seconds", where the model
        is most accurate).
    refine : bool
        Step 3: refine the 27 unknowns jointly (see the module docstring).
    full_scale : float
        Samples with ``|raw| >= full_scale`` count as saturated and are refused.
    pendulum_cov : array_like, shape (3, 3) or (4, 4), optional
        Covariance of the identified (ρ, η_Nms, z_g_m) (the leading block of
        :attr:`PendulumIdentification.covariance`; a 4×4 is cut to it). The
        reference signals inherit this error in every sample, so it is propagated into
        the sensor parameters' uncertainties (linearised: ``G Σ Gᵀ`` with
        ``G = (JᵀJ)⁻¹ Jᵀ ∂r/∂(ρ, η, z_g, t_r)``). None: the pendulum is taken as exact
        (only the release times' uncertainty is propagated).

    Returns
    -------
    DynamicCalibrationResult

    Raises
    ------
    InputError
        Missing mounting, NaNs, saturation, a trace that is too short or never swings.
    """
    t0 = time.perf_counter()
    prep = _prepare(trials, params, imu_distance_m, initial_angle_rad, window_s, full_scale)
    ga = accelerometer_guess or _first_guess_from_data(prep, "acc")
    gg = gyroscope_guess or _first_guess_from_data(prep, "gyr")
    # A given guess keeps its non-orthogonality (zero for Eq. 12-13, as in the thesis).
    xa, xg = _pack(ga), _pack(gg)
    wa, wg = 0.05, 0.01  # initial residual weights (typical noise, m/s² and rad/s)
    lim = math.radians(30.0)

    # Step 1: mounting angles per mounting, sensor parameters held.
    angles = np.zeros(9)
    for i, p in enumerate(prep):
        def f1(a: Array, i: int = i) -> Array:
            full = angles.copy()
            full[3 * i: 3 * i + 3] = a
            return _residual([p], xa, xg, full[3 * i: 3 * i + 3], wa, wg)
        r = least_squares(f1, np.zeros(3), bounds=(-lim, lim), method="trf")
        angles[3 * i: 3 * i + 3] = r.x

    # Step 2: 9 + 9 sensor parameters (Eq. 11), angles held; the instruments decouple.
    def f2(x: Array, which: str) -> Array:
        return _residual(prep, x if which == "acc" else xa, x if which == "gyr" else xg, angles, 1.0, 1.0, which)
    ra = least_squares(f2, xa, args=("acc",), method="trf", x_scale="jac")
    rg = least_squares(f2, xg, args=("gyr",), method="trf", x_scale="jac")
    xa, xg = ra.x, rg.x
    wa = float(np.sqrt(np.mean(ra.fun**2)))
    wg = float(np.sqrt(np.mean(rg.fun**2)))
    stage2 = {"accelerometer": xa.copy(), "gyroscope": xg.copy(), "angles_rad": angles.copy()}

    def f3(z: Array) -> Array:
        return _residual(prep, z[0:9], z[9:18], z[18:27], wa, wg)
    z = np.concatenate([xa, xg, angles])
    if refine:
        r3 = least_squares(f3, z, method="trf", x_scale="jac", xtol=1e-12, ftol=1e-12)
        z = r3.x
    r = f3(z)
    J = _jacobian(f3, z)
    n, npar = J.shape
    s2 = float(r @ r) / (n - npar)
    xa, xg, angles = z[0:9], z[9:18], z[18:27]
    Sq = np.zeros((3, 3)) if pendulum_cov is None else np.asarray(pendulum_cov, dtype=float)[:3, :3]
    if not np.all(np.isfinite(Sq)):
        raise InputError("pendulum_cov has non-finite entries: the pendulum identification gave no uncertainty")
    try:
        JtJ_inv = np.linalg.inv(J.T @ J)
        cov_noise = s2 * JtJ_inv
        # Reference error: every residual moves with (rho, eta, zg) and with its own
        # trial's release time. Linear propagation through the least-squares solution.
        Jp = _reference_jacobian(prep, angles, wa, wg)
        G = JtJ_inv @ (J.T @ Jp)
        Sp = _reference_covariance(prep, Sq)
        cov_ref = G @ Sp @ G.T
        u_noise = np.sqrt(np.clip(np.diag(cov_noise), 0, None))
        u_ref = np.sqrt(np.clip(np.diag(cov_ref), 0, None))
        u = np.sqrt(u_noise**2 + u_ref**2)
        rel_u = {p.axis: float(np.sqrt(Sp[3 + i, 3 + i])) for i, p in enumerate(prep)}
    except np.linalg.LinAlgError:
        u = u_noise = u_ref = np.full(npar, np.inf)
        rel_u = {p.axis: float("inf") for p in prep}
    res_a = _residual(prep, xa, xg, angles, 1.0, 1.0, "acc")
    res_g = _residual(prep, xa, xg, angles, 1.0, 1.0, "gyr")
    budget = {"accelerometer": {"noise": u_noise[0:9], "reference": u_ref[0:9]},
              "gyroscope": {"noise": u_noise[9:18], "reference": u_ref[9:18]}}
    return DynamicCalibrationResult(
        accelerometer=_unpack(xa, "m/s^2", u[0:9]), gyroscope=_unpack(xg, "rad/s", u[9:18]),
        mounting_error_rad={p.axis: angles[3 * i: 3 * i + 3] for i, p in enumerate(prep)},
        mounting_error_u_rad={p.axis: u[18 + 3 * i: 21 + 3 * i] for i, p in enumerate(prep)},
        rms_acc_m_s2=float(np.sqrt(np.mean(res_a**2))), rms_gyr_rad_s=float(np.sqrt(np.mean(res_g**2))),
        stage2=stage2, fit_time_s=time.perf_counter() - t0, n_samples=int(sum(p.acc.shape[0] for p in prep)),
        release_s={p.axis: p.release_s for p in prep}, release_u_s=rel_u, uncertainty_budget=budget,
    )


def _reference_jacobian(prep: list[_Prepared], angles: Array, wa: float, wg: float) -> Array:
    """∂(residual of :func:`_residual`)/∂(ρ, η, z_g, t_r,x, t_r,y, t_r,z), same row order."""
    blocks = []
    k = len(prep)
    for i, p in enumerate(prep):
        R = mounting_error_matrix(angles[3 * i: 3 * i + 3]) @ p.R_nom
        for dref, w in ((p.dref_acc, wa), (p.dref_gyr, wg)):
            d = -np.einsum("jk,nkp->njp", R, dref) / w  # (N, 3, 4)
            blk = np.zeros((d.shape[0] * 3, 3 + k))
            blk[:, :3] = d[..., :3].reshape(-1, 3)
            blk[:, 3 + i] = d[..., 3].reshape(-1)
            blocks.append(blk)
    return np.concatenate(blocks, axis=0)


def _reference_covariance(prep: list[_Prepared], Sq: Array) -> Array:
    """Covariance of (ρ, η, z_g, t_r per trial).

    Each release time is fitted with the pendulum held at its identified values, so
    ``t̂_r,i = t_r,i + g_i (q̂ - q) + e_i`` with ``e_i`` the trace's own noise
    (independent of q̂ and of the other trials).
    """
    k = len(prep)
    S = np.zeros((3 + k, 3 + k))
    S[:3, :3] = Sq
    for i, p in enumerate(prep):
        S[:3, 3 + i] = S[3 + i, :3] = Sq @ p.release_sens
        for j, q in enumerate(prep):
            S[3 + i, 3 + j] = p.release_sens @ Sq @ q.release_sens + (p.release_var_s2 if i == j else 0.0)
    return S


def _jacobian(f: Any, z: Array) -> Array:
    """Central differences with steps relative to each unknown's size (counts vs radians)."""
    h = 1e-6 * np.maximum(np.abs(z), 1e-2)
    cols = []
    for j in range(z.size):
        e = np.zeros_like(z)
        e[j] = h[j]
        cols.append((f(z + e) - f(z - e)) / (2 * h[j]))
    return np.stack(cols, axis=1)
