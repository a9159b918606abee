"""Magnetometer hard- and soft-iron calibration by ellipsoid fitting (thesis 1.1.3).

A calibrated magnetometer rotated in a homogeneous field reads points on a sphere
centred at the origin; soft iron turns the sphere into an ellipsoid and hard iron
moves its centre (thesis 1.1.3, refs. [19]-[21]). The raw samples are fitted with the
quadric ``(m - c)ᵀ A (m - c) = 1`` by linear least squares on
``a x² + b y² + c z² + 2f yz + 2g xz + 2h xy + 2p x + 2q y + 2r z = 1``; the
calibration is then ``physical = B · A^{1/2} (raw - c)`` with the symmetric square root
(the one that does not rotate the axes) and ``B`` the geometric-mean radius, so the
field strength keeps the raw unit. Samples in local disturbances (magnets, steel) sit
off the ellipsoid; they are dropped by iterated 3.5-MAD rejection.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..io.recording import InputError, Recording
from .artifact import ImuCalibration, InstrumentCalibration, recording_unit
from .error_model import SensorErrorModel
from .session import check_finite

__all__ = ["EllipsoidFit", "fit_ellipsoid", "MagnetometerCalibrationResult", "calibrate_magnetometer", "MIN_COVERAGE"]

#: Smallest / largest eigenvalue of the scatter of sample directions below which the
#: rotations did not span 3D (e.g. a turn about one axis): the fit would be a guess.
MIN_COVERAGE = 0.05


@dataclass
class EllipsoidFit:
    """Result of :func:`fit_ellipsoid`.

    Attributes
    ----------
    center : numpy.ndarray, shape (3,)
        Hard-iron offset, raw unit.
    matrix : numpy.ndarray, shape (3, 3)
        Soft-iron correction ``W`` (symmetric, positive definite): ``W (raw - center)``
        lies on a sphere of radius ``radius``.
    radius : float
        Field strength, raw unit.
    inliers : numpy.ndarray of bool, shape (N,)
        Samples kept after outlier rejection.
    coverage : float
        Smallest / largest eigenvalue of the covariance of the calibrated directions
        (1 for uniform coverage of the sphere, 0 for a turn about one axis).
    residual_sd : float
        SD of ``|W (raw - center)| - radius`` over the inliers, raw unit.
    model : str
        ``"ellipsoid"`` or ``"sphere"`` (what was fitted).
    """

    center: np.ndarray
    matrix: np.ndarray
    radius: float
    inliers: np.ndarray
    coverage: float
    residual_sd: float
    model: str = "ellipsoid"


def _sphere(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Hard iron only: ``|m|² = 2 c·m + (R² - |c|²)``, linear in ``c`` and the constant."""
    D = np.column_stack([2 * m, np.ones(len(m))])
    sol, *_ = np.linalg.lstsq(D, np.sum(m * m, axis=1), rcond=None)
    c = sol[:3]
    R2 = sol[3] + c @ c
    if not R2 > 0:
        raise InputError("magnetometer fit: the samples do not determine a sphere")
    return c, np.eye(3), float(np.sqrt(R2))


def _algebraic(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    x, y, z = m.T
    D = np.column_stack([x * x, y * y, z * z, 2 * y * z, 2 * x * z, 2 * x * y, 2 * x, 2 * y, 2 * z])
    sol, *_ = np.linalg.lstsq(D, np.ones(len(m)), rcond=None)
    a, b, c, f, g, h, p, q, r = sol
    A = np.array([[a, h, g], [h, b, f], [g, f, c]])
    v = np.array([p, q, r])
    try:
        center = -np.linalg.solve(A, v)
    except np.linalg.LinAlgError:
        raise InputError("magnetometer fit: the samples do not determine an ellipsoid (degenerate quadric)") from None
    k = 1.0 + center @ A @ center
    An = A / k
    w, V = np.linalg.eigh(An)
    if np.any(w <= 0):
        raise InputError("magnetometer fit: the quadric is not an ellipsoid (the data do not cover enough orientations)")
    radii = 1 / np.sqrt(w)
    R = float(np.prod(radii) ** (1 / 3))
    W = V @ np.diag(np.sqrt(w) * R) @ V.T
    return center, W, R


#: Coverage below which ``model="auto"`` fits hard iron only: the six soft-iron terms
#: are poorly determined along directions the sensor never pointed, and a wrong soft
#: iron tilts the field (BROAD trials, coverage 0.13-0.25: with the soft iron fitted the 9D error of trial 07 doubled).
AUTO_FULL_COVERAGE = 0.5


def fit_ellipsoid(raw: np.ndarray, n_iter: int = 3, reject_mad: float = 3.5, model: str = "auto") -> EllipsoidFit:
    """Fit a hard/soft-iron ellipsoid to raw magnetometer samples.

    Parameters
    ----------
    raw : numpy.ndarray, shape (N, 3)
        Finite raw samples of a sensor rotated through many orientations.
    n_iter : int
        Refits after rejecting samples off the ellipsoid.
    reject_mad : float
        Rejection threshold in MADs of the radial residual.
    model : {"auto", "ellipsoid", "sphere"}
        ``ellipsoid``: hard + soft iron (9 parameters); ``sphere``: hard iron only;
        ``auto``: the ellipsoid when the coverage is at least
        :data:`AUTO_FULL_COVERAGE`, else the sphere.

    Raises
    ------
    InputError
        Too few samples, a degenerate or non-ellipsoidal fit, or poor coverage.
    """
    raw = np.asarray(raw, dtype=float)
    if raw.ndim != 2 or raw.shape[1] != 3 or len(raw) < 50:
        raise InputError(f"magnetometer fit needs at least 50 samples of shape (N, 3), got {raw.shape}")
    # Centre and scale first: the quadric's design matrix is badly conditioned in µT or LSB.
    mu, sc = raw.mean(0), float(np.std(raw)) or 1.0
    m = (raw - mu) / sc
    if model not in ("auto", "ellipsoid", "sphere"):
        raise ValueError(f"model must be auto, ellipsoid or sphere, got {model!r}")

    def run(fit):
        keep = np.ones(len(m), bool)
        for _ in range(n_iter + 1):
            c, W, R = fit(m[keep])
            r = np.linalg.norm((m - c) @ W.T, axis=1) - R
            med = np.median(r[keep])
            mad = 1.4826 * np.median(np.abs(r[keep] - med)) + 1e-12
            new = np.abs(r - med) < reject_mad * mad
            if new.sum() < 50 or np.array_equal(new, keep):
                break
            keep = new
        u = (m[keep] - c) @ W.T
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        # Covariance, not second moment: a turn about one axis puts the directions on a
        # cone (a circle of the sphere), which has a large second moment on every axis
        # but no spread along the cone's axis. A circle lies on infinitely many spheres.
        ev = np.linalg.eigvalsh(np.cov(u.T))
        return c, W, R, keep, float(ev[0] / ev[-1])

    c, W, R, keep, coverage = run(_sphere)
    used = "sphere"
    if model == "ellipsoid" or (model == "auto" and coverage >= AUTO_FULL_COVERAGE):
        c, W, R, keep, coverage = run(_algebraic)
        used = "ellipsoid"
    if coverage < MIN_COVERAGE:
        raise InputError(
            f"magnetometer fit: the orientations cover too little of the sphere (coverage {coverage:.3f} < {MIN_COVERAGE}); "
            "rotate the sensor about all three axes"
        )
    center = mu + sc * c
    radius = R * sc
    res = np.linalg.norm((raw[keep] - center) @ W.T, axis=1) - radius
    return EllipsoidFit(center, W, float(radius), keep, coverage, float(np.std(res)), used)


@dataclass
class MagnetometerCalibrationResult:
    """Result of :func:`calibrate_magnetometer`: the artifact and per-sensor figures (``|m|`` before / after)."""

    calibration: ImuCalibration
    fits: dict[str, EllipsoidFit]
    per_sensor: list[dict[str, Any]] = field(default_factory=list)
    fit_time_s: float = 0.0


def calibrate_magnetometer(rec: Recording, **kwargs: Any) -> MagnetometerCalibrationResult:
    """Hard/soft-iron calibration of every sensor's magnetometer in a recording.

    Parameters
    ----------
    rec : Recording
        Raw magnetometer data in ``rec.mag`` (unit ``source["mag_unit"]``), the sensor
        turned through many orientations. Non-finite samples raise.
    **kwargs
        Passed to :func:`fit_ellipsoid`.

    Returns
    -------
    MagnetometerCalibrationResult
    """
    t0 = time.perf_counter()
    where = str(rec.source.get("path", "recording"))
    if rec.mag is None:
        raise InputError(f"{where}: no magnetometer data ('mag')")
    unit = recording_unit(rec, "mag")
    if unit is None:
        raise InputError(f"{where}: the magnetometer unit is unknown (source['mag_unit'], --mag-unit)")
    sensors: dict[str, dict[str, InstrumentCalibration]] = {}
    fits: dict[str, EllipsoidFit] = {}
    rows = []
    for j, sid in enumerate(rec.sensor_ids):
        m = rec.mag[:, j]
        check_finite(m, where, f"mag (sensor {sid})", rec.source.get("first_line"))
        fit = fit_ellipsoid(m, **kwargs)
        model = SensorErrorModel.from_matrix(fit.matrix, fit.center, unit=unit, raw_unit=unit)
        before = np.linalg.norm(m, axis=1)
        after = np.linalg.norm(model.apply(m), axis=1)
        q = {
            "norm_mean_before": float(before.mean()), "norm_sd_before": float(before.std()),
            "norm_mean_after": float(after.mean()), "norm_sd_after": float(after.std()),
            "norm_sd_after_inliers": float(after[fit.inliers].std()), "inlier_fraction": float(fit.inliers.mean()),
            "coverage": fit.coverage, "model": fit.model, "field_strength": fit.radius, "unit": unit,
        }
        fits[sid] = fit
        rows.append({"sensor": sid, "n_samples": int(len(m)), **q})
        sensors[sid] = {"magnetometer": InstrumentCalibration(model, f"{fit.model}_fit", {"file": where, "n_samples": int(len(m))}, q)}
    cal = ImuCalibration(sensors, sources=[{"kind": "magnetometer_rotations", "file": where}])
    return MagnetometerCalibrationResult(cal, fits, rows, time.perf_counter() - t0)
