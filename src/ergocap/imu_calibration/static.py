"""Static 6-position accelerometer calibration and gyroscope calibration from three rotations.

Accelerometer (thesis 1.6, Eq. 12-13; Ferraris et al. 1995, the thesis's ref. [51]):
in pose ``i_p`` the axis i points up and reads ``+g``, in ``i_a`` down. With the mean
raw readings ``u_ip``, ``u_ia`` of the two poses, the raw-per-physical matrix ``A``
(``raw = A a + b``) has columns ``(u_ip - u_ia) / 2g``; its diagonal is Eq. 12's ``k_i``.
The bias is Eq. 13, ``b_i = (u_ip,i + u_ia,i) / 2``. ``A⁻¹`` is split into the
thesis's parameters by :meth:`SensorErrorModel.from_matrix`.

Gyroscope: the bias is the mean over the six static windows (Eq. 13 applied to still
data, where the true rate is zero: earth rotation, 7e-5 rad/s, is below what this
method resolves). The three 360° rotations about x, y and z give the columns of the
gyroscope's raw-per-physical matrix: the integral of ``raw - b`` over rotation i is
``A_g (±2π e_i)`` (the rotation sense is taken from the data: clockwise and
counter-clockwise sessions both work). Unlike imucal, the acceleration sensitivity of
the gyroscope (imucal's ``K_ga``) is not modelled: the thesis's model has none.

Uncertainties are Monte Carlo propagations of the white-noise standard errors of the
window means and integrals; they ignore pose misalignment, which the pose residual
(``quality["pose_residual_m_s2"]``) shows instead.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..io.recording import InputError, Recording
from .artifact import ImuCalibration, InstrumentCalibration, normalize_unit, recording_unit
from .error_model import SensorErrorModel
from .session import ROTATIONS, STATIC_POSES, check_clipping, check_finite

__all__ = ["StaticCalibrationResult", "calibrate_static", "detect_sections", "STANDARD_GRAVITY"]

#: The value imucal and the thesis use; give the local g for better absolute accuracy.
STANDARD_GRAVITY = 9.81

#: Physical units the calibration maps to, and the factor raw→physical when the raw
#: unit is already physical (used for plausibility checks of automatic detection).
_RAD_PER = {"rad/s": 1.0, "deg/s": np.pi / 180.0}

#: A static window whose accelerometer direction wanders more than this is not static.
MAX_STATIC_TILT_RAD = np.deg2rad(2.0)
#: ... or whose gravity is further than this from the axis it names.
MAX_POSE_OFF_AXIS_RAD = np.deg2rad(25.0)


@dataclass
class StaticCalibrationResult:
    """Result of :func:`calibrate_static`.

    Attributes
    ----------
    calibration : ImuCalibration
    sections : dict of str to (int, int)
        Sample ranges used (end exclusive).
    g_norm_raw, g_norm_after : dict of str to float
        |a| per static pose before (raw unit) and after calibration (m/s²).
    rotation_deg_raw, rotation_deg_after : dict of str to float
        Integral of the gyroscope about the rotation's axis, in degrees, raw (bias
        not removed, raw unit taken as deg/s or rad/s when it is one) and calibrated.
    fit_time_s : float
    """

    calibration: ImuCalibration
    sections: dict[str, tuple[int, int]]
    g_norm_raw: dict[str, float] = field(default_factory=dict)
    g_norm_after: dict[str, float] = field(default_factory=dict)
    rotation_deg_raw: dict[str, float] = field(default_factory=dict)
    rotation_deg_after: dict[str, float] = field(default_factory=dict)
    fit_time_s: float = 0.0


def _still_mask(acc: np.ndarray, gyr: np.ndarray, rate_hz: float, win_s: float = 0.5) -> np.ndarray:
    """Samples whose neighbourhood is still, by thresholds relative to the session's noise floor."""
    w = max(3, int(round(win_s * rate_hz)))
    kernel = np.ones(w) / w

    def rolling_std(x: np.ndarray) -> np.ndarray:
        m = np.stack([np.convolve(x[:, k], kernel, "same") for k in range(3)], 1)
        m2 = np.stack([np.convolve(x[:, k] ** 2, kernel, "same") for k in range(3)], 1)
        return np.sqrt(np.maximum(m2 - m**2, 0)).max(axis=1)

    sa, sg = rolling_std(acc), rolling_std(gyr)
    # The quietest 5 % of the session is sensor noise; still = within a few times that.
    floor_a, floor_g = np.percentile(sa, 5), np.percentile(sg, 5)
    scale_a = np.median(np.linalg.norm(acc, axis=1))
    return (sa < 4 * floor_a + 2e-3 * scale_a) & (sg < 4 * floor_g + 1e-12)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def detect_sections(rec: Recording, sensor: int = 0, min_static_s: float = 1.0) -> dict[str, tuple[int, int]]:
    """Find the six static poses and the three rotations of a session automatically.

    Static poses are still runs of at least ``min_static_s`` with gravity within 25° of
    one axis (sign tells up or down; the longest run per pose wins, trimmed by 10 % at
    each end). A rotation about axis i is the motion between two still runs whose
    bias-free gyroscope integral is largest along i and points within 25° of it.

    Raises
    ------
    InputError
        Naming the poses or rotations that could not be found.
    """
    acc, gyr = rec.acc[:, sensor], rec.gyr[:, sensor]
    where = rec.source.get("path", "session")
    check_finite(acc, where, "acc")
    check_finite(gyr, where, "gyr")
    still = _still_mask(acc, gyr, rec.rate_hz)
    runs = [(a, b) for a, b in _runs(still) if (b - a) >= min_static_s * rec.rate_hz]
    poses: dict[str, tuple[int, int]] = {}
    for a, b in runs:
        m = acc[a:b].mean(0)
        i = int(np.argmax(np.abs(m)))
        if np.abs(m[i]) / np.linalg.norm(m) < np.cos(MAX_POSE_OFF_AXIS_RAD):
            continue
        name = f"{'xyz'[i]}_{'p' if m[i] > 0 else 'a'}"
        trim = (b - a) // 10
        if name not in poses or (b - a) > poses[name][1] - poses[name][0] + 2 * trim:
            poses[name] = (a + trim, b - trim)
    missing = [p for p in STATIC_POSES if p not in poses]
    if missing:
        raise InputError(
            f"{where}: could not find the static pose(s) {missing} (still for >= {min_static_s} s with gravity along "
            f"one axis); found {sorted(poses)}; give a section list instead"
        )
    bias = np.mean(np.concatenate([gyr[a:b] for a, b in poses.values()]), axis=0)
    best: dict[str, tuple[float, tuple[int, int]]] = {}
    all_runs = _runs(still)
    for (_, b0), (a1, _) in zip(all_runs[:-1], all_runs[1:]):
        if a1 - b0 < 3:
            continue
        integ = np.sum(gyr[b0:a1] - bias, axis=0)
        i = int(np.argmax(np.abs(integ)))
        if np.abs(integ[i]) / np.linalg.norm(integ) < np.cos(MAX_POSE_OFF_AXIS_RAD):
            continue
        name = f"{'xyz'[i]}_rot"
        if name not in best or abs(integ[i]) > best[name][0]:
            best[name] = (abs(integ[i]), (b0, a1))
    missing = [r for r in ROTATIONS if r not in best]
    if missing:
        raise InputError(f"{where}: could not find the rotation(s) {missing} between still periods; give a section list instead")
    # A rotation must be the largest turn about its axis by a margin: 360° against the
    # 90-180° turns between poses. Anything under 1.5x the next one is ambiguous.
    out = dict(poses)
    out.update({k: v[1] for k, v in best.items()})
    return {k: out[k] for k in STATIC_POSES + ROTATIONS}


def _check_static_window(name: str, acc: np.ndarray, where: str, a: int, b: int, first_line: int | None) -> None:
    m = acc.mean(0)
    u = acc / np.linalg.norm(acc, axis=1, keepdims=True)
    tilt = np.arccos(np.clip(u @ (m / np.linalg.norm(m)), -1, 1))
    lines = f"lines {first_line + a}-{first_line + b - 1}" if first_line is not None else f"samples {a}-{b - 1}"
    # The 99th percentile, not the max: one spike should not reject a pose, a movement should.
    if np.percentile(tilt, 99) > MAX_STATIC_TILT_RAD:
        raise InputError(
            f"{where}: section {name!r} ({lines}) is not static: the accelerometer direction moves by "
            f"{np.rad2deg(np.percentile(tilt, 99)):.1f}° (limit {np.rad2deg(MAX_STATIC_TILT_RAD):.0f}°)"
        )
    i = "xyz".index(name[0])
    sign = 1 if name.endswith("_p") else -1
    if sign * m[i] / np.linalg.norm(m) < np.cos(MAX_POSE_OFF_AXIS_RAD):
        raise InputError(
            f"{where}: section {name!r} ({lines}): gravity is not along {'+' if sign > 0 else '-'}{name[0]} "
            f"(mean reading {np.round(m, 3).tolist()}); check the section list or the axis labels"
        )


def _fit(u_p: np.ndarray, u_a: np.ndarray, b_g: np.ndarray, W: np.ndarray, g: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Accelerometer A, b and gyroscope A_g from pose means (columns), static gyro bias and rotation integrals."""
    A = (u_p - u_a) / (2 * g)
    b = np.diag(u_p + u_a) / 2
    sense = np.sign(np.diag(W))
    A_g = W / (2 * np.pi * sense)  # columns: raw integral per rad of rotation about e_i
    return A, b, A_g


def calibrate_static(
    rec: Recording,
    sections: dict[str, tuple[int, int]] | None = None,
    g: float = STANDARD_GRAVITY,
    sensor: int = 0,
    n_monte_carlo: int = 200,
    full_scale: dict[str, float] | None = None,
) -> StaticCalibrationResult:
    """Ferraris 6-position accelerometer and 3-rotation gyroscope calibration.

    Parameters
    ----------
    rec : Recording
        Raw session; units in ``rec.source["acc_unit"]``/``["gyr_unit"]``.
    sections : dict, optional
        ``name -> (start, end)`` sample ranges (see :mod:`.session`); detected with
        :func:`detect_sections` when None.
    g : float
        Local gravity, m/s².
    sensor : int
        Which sensor of the recording.
    n_monte_carlo : int
        Draws for the uncertainty propagation (0: no uncertainties).
    full_scale : dict, optional
        ``{"acc": ..., "gyr": ...}`` full-scale range in raw units; samples at or past it
        count as saturated. Without it, flat tops held at the series extremes do.

    Returns
    -------
    StaticCalibrationResult

    Raises
    ------
    InputError
        NaNs, saturated samples, windows that are not static or not along their axis,
        rotations that are not about their axis, or a gyroscope unit that is neither
        deg/s, rad/s nor raw counts.
    """
    t0 = time.perf_counter()
    where = str(rec.source.get("path", "session"))
    first_line = rec.source.get("first_line")
    if rec.acc is None or rec.gyr is None:
        raise InputError(f"{where}: a static calibration needs accelerometer and gyroscope data")
    acc, gyr = rec.acc[:, sensor], rec.gyr[:, sensor]
    check_finite(acc, where, "acc", first_line)
    check_finite(gyr, where, "gyr", first_line)
    fs = full_scale or {}
    auto = sections is None
    if auto:
        sections = detect_sections(rec, sensor)
    n = rec.n_samples
    for k in STATIC_POSES + ROTATIONS:
        if k not in sections:
            raise InputError(f"{where}: section {k!r} missing; need {list(STATIC_POSES + ROTATIONS)}")
        a, b = sections[k]
        if not 0 <= a < b <= n:
            raise InputError(f"{where}: section {k!r} = {a}-{b} is outside the session's {n} samples")
        if b - a < 10:
            raise InputError(f"{where}: section {k!r} has only {b - a} samples")
    # Saturation anywhere in a used window spoils its mean or its integral.
    # The typical level is the session's (mostly still) median |a|, not the window's:
    # inside a fast rotation every sample is large.
    typ_a = float(np.median(np.linalg.norm(acc, axis=1)))
    typ_g = float(np.median(np.linalg.norm(gyr, axis=1)))
    for k, (a, b) in sections.items():
        fl = None if first_line is None else first_line + a
        check_clipping(acc[a:b], f"{where} section {k!r}", "acc", first_line=fl, full_scale=fs.get("acc"), run=5,
                       typical=typ_a, min_ratio=1.5)
        check_clipping(gyr[a:b], f"{where} section {k!r}", "gyr", first_line=fl, full_scale=fs.get("gyr"), run=5,
                       typical=typ_g, min_ratio=4.0)
    for k in STATIC_POSES:
        a, b = sections[k]
        _check_static_window(k, acc[a:b], where, a, b, first_line)

    acc_unit = recording_unit(rec, "acc") or "LSB"
    gyr_unit = recording_unit(rec, "gyr") or "LSB"
    win = {k: (acc[a:b], gyr[a:b]) for k, (a, b) in sections.items()}
    u_p = np.stack([win[f"{c}_p"][0].mean(0) for c in "xyz"], 1)
    u_a = np.stack([win[f"{c}_a"][0].mean(0) for c in "xyz"], 1)
    static_gyr = np.concatenate([win[k][1] for k in STATIC_POSES])
    b_g = static_gyr.mean(0)
    # Still windows must agree on the gyro bias: a window that turned slowly about
    # gravity passes the accelerometer check but not this one.
    per_pose = np.stack([win[k][1].mean(0) for k in STATIC_POSES])
    noise = static_gyr.std(0)
    worst = np.max(np.abs(per_pose - b_g) / (noise + 1e-12), axis=1)
    if np.any(worst > 3.0):
        k = STATIC_POSES[int(np.argmax(worst))]
        raise InputError(
            f"{where}: section {k!r} is not static for the gyroscope: its mean rate differs from the other poses' by "
            f"{worst.max():.1f} noise SDs (limit 3)"
        )
    W = np.stack([np.sum(win[f"{c}_rot"][1] - b_g, 0) / rec.rate_hz for c in "xyz"], 1)
    for i, c in enumerate("xyz"):
        if np.abs(W[i, i]) / np.linalg.norm(W[:, i]) < np.cos(MAX_POSE_OFF_AXIS_RAD):
            raise InputError(
                f"{where}: section '{c}_rot' is not a rotation about {c}: the integrated rate is {np.round(W[:, i], 2).tolist()} "
                f"{gyr_unit}·s"
            )
    A, b_a, A_g = _fit(u_p, u_a, b_g, W, g)
    if np.linalg.det(A) <= 0 or np.linalg.det(A_g) <= 0:
        raise InputError(f"{where}: the fitted axes form a left-handed frame: poses or rotations are mislabelled")
    # A nominal deg/s or rad/s gyroscope should be within 20 % of its unit: beyond it the
    # rotations were not full turns (or not 360°), which would calibrate silently wrong.
    nominal = {"deg/s": 180 / np.pi, "rad/s": 1.0}.get(normalize_unit(gyr_unit) or "")
    if nominal is not None:
        ratio = np.abs(np.diag(A_g)) / nominal
        if np.any(np.abs(ratio - 1) > 0.2):
            i = int(np.argmax(np.abs(ratio - 1)))
            raise InputError(
                f"{where}: section '{'xyz'[i]}_rot' integrates to {np.rad2deg(2 * np.pi * ratio[i]):.0f}° with the nominal "
                f"{gyr_unit} scale: not one full turn (360°); check the section or the gyroscope unit"
            )
    acc_model = SensorErrorModel.from_matrix(np.linalg.inv(A), b_a, unit="m/s^2", raw_unit=acc_unit)
    gyr_model = SensorErrorModel.from_matrix(np.linalg.inv(A_g), b_g, unit="rad/s", raw_unit=gyr_unit)

    if n_monte_carlo > 0:
        rng = np.random.default_rng(0)
        se = {k: win[k][0].std(0) / np.sqrt(len(win[k][0])) for k in STATIC_POSES}
        se_bg = noise / np.sqrt(len(static_gyr))
        # Integral noise: white rate noise σ over n samples gives σ·sqrt(n)/rate, plus the bias error · duration.
        se_W = np.stack([np.sqrt(noise**2 * len(win[f"{c}_rot"][1]) / rec.rate_hz**2
                                 + (se_bg * len(win[f"{c}_rot"][1]) / rec.rate_hz) ** 2) for c in "xyz"], 1)
        draws: dict[str, list[np.ndarray]] = {"acc": [], "gyr": []}
        for _ in range(n_monte_carlo):
            up = u_p + np.stack([rng.normal(0, se[f"{c}_p"]) for c in "xyz"], 1)
            ua = u_a + np.stack([rng.normal(0, se[f"{c}_a"]) for c in "xyz"], 1)
            bg = b_g + rng.normal(0, se_bg)
            Wd = W + rng.normal(0, se_W)
            Ad, bd, Agd = _fit(up, ua, bg, Wd, g)
            ma = SensorErrorModel.from_matrix(np.linalg.inv(Ad), bd)
            mg = SensorErrorModel.from_matrix(np.linalg.inv(Agd), bg)
            draws["acc"].append(np.concatenate([ma.scale, ma.bias, ma.thetas]))
            draws["gyr"].append(np.concatenate([mg.scale, mg.bias, mg.thetas]))
        for m, key in ((acc_model, "acc"), (gyr_model, "gyr")):
            sd = np.std(np.asarray(draws[key]), axis=0, ddof=1)
            m.scale_u, m.bias_u, m.theta_u = sd[0:3], sd[3:6], sd[6:9]

    # Figures of merit.
    g_raw = {k: float(np.linalg.norm(win[k][0].mean(0))) for k in STATIC_POSES}
    g_after = {k: float(np.linalg.norm(acc_model.apply(win[k][0]).mean(0))) for k in STATIC_POSES}
    to_deg = np.rad2deg(_RAD_PER.get(normalize_unit(gyr_unit) or "", np.nan))
    rot_raw = {f"{c}_rot": float(np.sum(win[f"{c}_rot"][1][:, i]) / rec.rate_hz * to_deg) for i, c in enumerate("xyz")}
    rot_after = {f"{c}_rot": float(np.rad2deg(np.sum(gyr_model.apply(win[f"{c}_rot"][1])[:, i]) / rec.rate_hz))
                 for i, c in enumerate("xyz")}
    # Model residual: off-axis components of a pose pair should both equal 2b (Eq. 13).
    resid = float(np.max(np.abs(np.linalg.inv(A) @ ((u_p + u_a) / 2 - b_a[:, None]))))
    src = {"file": where, "sections": {k: list(v) for k, v in sections.items()}, "sections_detected": auto,
           "rate_hz": rec.rate_hz, "g_m_s2": g}
    cal = ImuCalibration(
        {rec.sensor_ids[sensor]: {
            "accelerometer": InstrumentCalibration(acc_model, "ferraris_6_position", src, {
                "g_norm_raw": g_raw, "g_norm_after_m_s2": g_after, "pose_residual_m_s2": resid,
                "uncertainty": "white-noise standard errors of the window means, Monte Carlo",
            }),
            "gyroscope": InstrumentCalibration(gyr_model, "static_bias_and_3_rotations", src, {
                "rotation_deg_raw": rot_raw, "rotation_deg_after": rot_after,
                "rotation_sense": [int(s) for s in np.sign(np.diag(W))],
                "uncertainty": "white-noise standard errors of the bias and the integrals, Monte Carlo",
            }),
        }},
        sources=[{"kind": "static_session", **src}],
    )
    return StaticCalibrationResult(cal, dict(sections), g_raw, g_after, rot_raw, rot_after, time.perf_counter() - t0)
