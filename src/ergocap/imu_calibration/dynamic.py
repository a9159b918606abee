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
   leave that error in the angles. The standard uncertainties come from the Jacobian
   of this last step (``s² (JᵀJ)⁻¹`` per instrument-weighted residuals).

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

from ..io.recording import InputError
from ..rotations import as_matrix, from_euler
from .artifact import ImuCalibration, InstrumentCalibration
from .error_model import SensorErrorModel, T_matrix
from .pendulum import PendulumParams, encoder_angles, simulate_motion
from .pendulum_identify import release_time
from .session import check_clipping, check_finite

__all__ = [
    "NOMINAL_MOUNTINGS", "mounting_error_matrix", "reference_signals", "PendulumTrial", "SimulatedTrial",
    "simulate_trial", "six_position_guess", "DynamicCalibrationResult", "calibrate_pendulum",
    "INT16_MAX", "THESIS_GYROSCOPE", "THESIS_ACCELEROMETER",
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

    def calibration(self, sensor_id: str = "imu", source: dict[str, Any] | None = None) -> ImuCalibration:
        """The result as an :class:`ImuCalibration` artifact (method ``"pendulum"``)."""
        q = {"rms_acc_m_s2": self.rms_acc_m_s2, "rms_gyr_rad_s": self.rms_gyr_rad_s,
             "mounting_error_deg": {k: np.degrees(v).tolist() for k, v in self.mounting_error_rad.items()},
             "mounting_error_u_deg": {k: np.degrees(v).tolist() for k, v in self.mounting_error_u_rad.items()},
             "n_samples": self.n_samples, "fit_time_s": self.fit_time_s}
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
    out = []
    for tr in trials:
        check_clipping(tr.acc_raw, tr.where, "acc", first_line=tr.first_line, full_scale=full_scale)
        check_clipping(tr.gyr_raw, tr.where, "gyr", first_line=tr.first_line, full_scale=full_scale)
        t = tr.time_s
        if tr.release_s is not None:
            t_r = float(tr.release_s)
        elif tr.angle_rad is not None:
            cfg_like = _Cfg(params, initial_angle_rad)
            t_r = release_time(t, tr.angle_rad, cfg_like, params.zg_m, tr.where)  # type: ignore[arg-type]
        else:
            t_r = float(t[0])
        keep = t <= t_r + window_s
        t, acc, gyr = t[keep], tr.acc_raw[keep], tr.gyr_raw[keep]
        after = t > t_r
        if after.sum() < 50:
            raise InputError(f"{tr.where}: trace too short: {int(after.sum())} samples after the release at "
                             f"{t_r:.3f} s, need at least 50")
        th = np.full(t.size, initial_angle_rad)
        w = np.zeros(t.size)
        wd = np.zeros(t.size)
        m = simulate_motion(params, np.concatenate([[t_r], t[after]]), initial_angle_rad)
        th[after], w[after], wd[after] = m.theta_rad[1:], m.omega_rad_s[1:], m.omega_dot_rad_s2[1:]
        if np.ptp(th) < 0.1:  # pragma: no cover - guarded by the model
            raise InputError(f"{tr.where}: the pendulum never swings")
        gP, aP = reference_signals(th, w, wd, imu_distance_m, params.g_m_s2)
        # ω̇ steps from 0 to its free-fall value at the release, which falls between
        # samples: the samples next to it have no trustworthy reference.
        dt = float(np.median(np.diff(t)))
        ok = np.abs(t - t_r) > 1.5 * dt
        acc, gyr, aP, gP, after = acc[ok], gyr[ok], aP[ok], gP[ok], after[ok]
        gyr_span = np.ptp(gyr[after] @ NOMINAL_MOUNTINGS[tr.axis][:, 0])
        if gyr_span < 20 * max(np.std(gyr[~after], axis=0).max() if (~after).sum() > 5 else 1.0, 1.0):
            raise InputError(f"{tr.where}: the gyroscope axis {tr.axis} barely moves (span {gyr_span:.1f} counts): "
                             f"the pendulum never swings, or the trial is not mounted on axis {tr.axis}")
        out.append(_Prepared(tr.axis, acc, gyr, aP, gP, NOMINAL_MOUNTINGS[tr.axis]))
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
    try:
        cov = s2 * np.linalg.inv(J.T @ J)
        u = np.sqrt(np.clip(np.diag(cov), 0, None))
    except np.linalg.LinAlgError:
        u = np.full(npar, np.inf)
    xa, xg, angles = z[0:9], z[9:18], z[18:27]
    res_a = _residual(prep, xa, xg, angles, 1.0, 1.0, "acc")
    res_g = _residual(prep, xa, xg, angles, 1.0, 1.0, "gyr")
    return DynamicCalibrationResult(
        accelerometer=_unpack(xa, "m/s^2", u[0:9]), gyroscope=_unpack(xg, "rad/s", u[9:18]),
        mounting_error_rad={p.axis: angles[3 * i: 3 * i + 3] for i, p in enumerate(prep)},
        mounting_error_u_rad={p.axis: u[18 + 3 * i: 21 + 3 * i] for i, p in enumerate(prep)},
        rms_acc_m_s2=float(np.sqrt(np.mean(res_a**2))), rms_gyr_rad_s=float(np.sqrt(np.mean(res_g**2))),
        stage2=stage2, fit_time_s=time.perf_counter() - t0, n_samples=int(sum(p.acc.shape[0] for p in prep)),
    )


def _jacobian(f: Any, z: Array) -> Array:
    """Central differences with steps relative to each unknown's size (counts vs radians)."""
    h = 1e-6 * np.maximum(np.abs(z), 1e-2)
    cols = []
    for j in range(z.size):
        e = np.zeros_like(z)
        e[j] = h[j]
        cols.append((f(z + e) - f(z - e)) / (2 * h[j]))
    return np.stack(cols, axis=1)
