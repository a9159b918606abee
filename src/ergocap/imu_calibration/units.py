"""Units of raw IMU data: convert the declared ones to SI, and check that they are plausible.

:func:`to_si` converts what a recording declares (``source["acc_unit"]``, ``["gyr_unit"]``):
accelerometer g → m/s², gyroscope deg/s → rad/s. Counts (LSB) have no fixed factor: they
need an IMU calibration.

:func:`check_units` tests the declared units against physics, so that a wrong one is
named instead of fused into confident nonsense:

- accelerometer: at rest it reads gravity, so the median |acc| is 9.81 in m/s², 1 in g,
  hundreds or thousands in counts;
- gyroscope: while the sensor tilts, the direction of gravity in the sensor frame turns
  against the sensor's rotation, ``du/dt = -ω × u`` (``u = acc/|acc|`` near rest). The
  least-squares scale ``s`` of ``-ω × u`` that fits the measured ``du/dt`` is 1 for a
  gyroscope in rad/s, 1/57.3 for one in deg/s read as rad/s, 57.3 the other way round.
  Only tilting motion tells (a turn about the vertical leaves ``u`` still); without
  enough of it, the check falls back on the largest rate (above 35 rad/s — 2000°/s, the
  range of common MEMS gyroscopes — is no human motion).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from ..errors import InputError
from ..io.recording import Recording
from .artifact import normalize_unit, recording_unit

__all__ = ["to_si", "check_units", "gyroscope_scale", "UNIT_FACTORS"]

#: Factor to SI of each convertible unit, per field.
UNIT_FACTORS: dict[str, dict[str, float]] = {
    "acc": {"m/s^2": 1.0, "g": 9.80665},
    "gyr": {"rad/s": 1.0, "deg/s": math.pi / 180.0},
}
_SI = {"acc": "m/s^2", "gyr": "rad/s"}
_DEG = 180.0 / math.pi


def to_si(rec: Recording) -> tuple[Recording, list[str]]:
    """The recording with its accelerometer in m/s² and gyroscope in rad/s, and what was converted.

    Raises
    ------
    InputError
        A declared unit with no fixed factor (counts, an unknown name): apply an IMU
        calibration first.
    """
    where = str(rec.source.get("path", "recording"))
    out, notes, source = rec, [], dict(rec.source)
    for f in ("acc", "gyr"):
        a = getattr(rec, f)
        if a is None:
            continue
        u = recording_unit(rec, f)
        if u == _SI[f]:
            continue
        k = UNIT_FACTORS[f].get(u or "")
        if k is None:
            raise InputError(f"{where}: field {f!r} is in {u!r}, which has no fixed factor to {_SI[f]}: apply an IMU "
                             f"calibration first (ergocap calibrate-imu), or declare one of "
                             f"{', '.join(UNIT_FACTORS[f])}")
        out = replace(out, **{f: a * k})
        source[f"{f}_unit"] = _SI[f]
        notes.append(f"{f} converted from {u} to {_SI[f]} (x {k:.6g})")
    if notes:
        source["converted"] = [*source.get("converted", []), *notes]
        out = replace(out, source=source)
    return out, notes


def gyroscope_scale(acc: np.ndarray, gyr: np.ndarray, rate_hz: float) -> tuple[float | None, float]:
    """Scale that maps the gyroscope onto the turning of gravity in the sensor frame (see the module docstring).

    Parameters
    ----------
    acc, gyr : numpy.ndarray, shape (N, 3)
        One sensor; the gyroscope in the unit under test, taken as rad/s.
    rate_hz : float

    Returns
    -------
    scale : float or None
        ``s`` with ``du/dt ≈ -s (ω × u)``; None when the take has too little tilting motion.
    support_rad : float
        How much gravity turned in the sensor over the samples used (rad): the evidence.
    """
    a = np.asarray(acc, float)
    w = np.asarray(gyr, float)
    ok = np.isfinite(a).all(axis=1) & np.isfinite(w).all(axis=1)
    if ok.sum() < 20:
        return None, 0.0
    # Smooth both over ~0.1 s (the same filter: a common delay cancels), then differentiate u.
    k = max(1, int(round(0.1 * rate_hz)))
    ker = np.ones(k) / k

    def smooth(x: np.ndarray) -> np.ndarray:
        x = np.where(ok[:, None], x, 0.0)
        return np.stack([np.convolve(x[:, i], ker, mode="same") for i in range(3)], axis=1)

    As, Ws = smooth(a), smooth(w)
    norm = np.linalg.norm(As, axis=1)
    u = As / np.maximum(norm, 1e-9)[:, None]
    du = np.gradient(u, 1.0 / rate_hz, axis=0)
    c = np.cross(Ws, u)
    # Near rest only (gravity dominates the accelerometer), valid neighbourhoods only.
    okw = np.convolve(ok.astype(float), ker, mode="same") > 0.999
    g_med = np.median(norm[okw]) if okw.any() else np.nan
    calm = okw & (np.abs(norm - g_med) < 0.15 * g_med)
    den = float(np.sum(c[calm] ** 2))
    support = float(np.sum(np.linalg.norm(du[calm], axis=1)) / rate_hz)
    if den <= 0 or support < 0.5:  # less than ~30° of tilting in all: no evidence
        return None, support
    return float(-np.sum(du[calm] * c[calm]) / den), support


def check_units(rec: Recording) -> dict[str, Any]:
    """Check that SI-declared accelerometer and gyroscope data are plausibly in those units.

    Parameters
    ----------
    rec : Recording
        After :func:`to_si` (the arrays declared m/s² and rad/s).

    Returns
    -------
    dict
        Per sensor: ``acc_median_norm``, ``gyr_scale`` (1 when consistent, None when the
        motion cannot tell), ``gyr_support_rad``, ``gyr_peak_rad_s``.

    Raises
    ------
    InputError
        A unit that does not fit the data, naming the likely one (``deg/s`` for a
        gyroscope read as rad/s, ``g`` for an accelerometer read as m/s², counts).
    """
    where = str(rec.source.get("path", "recording"))
    out: dict[str, Any] = {}
    for j, sid in enumerate(rec.sensor_ids):
        row: dict[str, Any] = {}
        who = f"{where}: sensor {sid!r}"
        if rec.acc is not None and normalize_unit(recording_unit(rec, "acc")) == "m/s^2":
            a = rec.acc[:, j]
            n = np.linalg.norm(a[np.isfinite(a).all(axis=1)], axis=1)
            med = float(np.median(n)) if n.size else float("nan")
            row["acc_median_norm"] = med
            if med == med and not 7.0 < med < 12.5:
                likely = ("g (median |acc| ≈ 1)" if 0.7 < med < 1.3 else
                          "counts (LSB) of an uncalibrated sensor" if med > 50 else "an unknown unit")
                raise InputError(f"{who}: the accelerometer is declared in m/s^2 but its median |acc| is {med:.3g}, not "
                                 f"gravity (9.81): it looks like {likely}; declare its unit (--acc-unit) or apply an "
                                 "IMU calibration")
        if rec.gyr is not None and rec.acc is not None and normalize_unit(recording_unit(rec, "gyr")) == "rad/s":
            g = rec.gyr[:, j]
            fin = np.isfinite(g).all(axis=1)
            peak = float(np.percentile(np.linalg.norm(g[fin], axis=1), 99.9)) if fin.any() else 0.0
            s, support = gyroscope_scale(rec.acc[:, j], g, rec.rate_hz)
            row.update(gyr_scale=s, gyr_support_rad=support, gyr_peak_rad_s=peak)
            if s is not None and not 0.25 < s < 4.0:
                if 0.25 < s * _DEG < 4.0:
                    likely = "deg/s: the data read as rad/s turn 57 times faster than gravity does in the sensor"
                    fix = "declare --gyr-unit deg/s"
                elif 0.25 < s / _DEG < 4.0:
                    likely = "rad/s declared as deg/s (converted twice): gravity turns 57 times faster than the data say"
                    fix = "declare --gyr-unit rad/s"
                else:
                    likely = f"neither rad/s nor deg/s (the rotation is {1 / s:.3g} times what gravity shows)" if s else \
                        "uncorrelated with the accelerometer"
                    fix = "check the unit or apply an IMU calibration"
                raise InputError(f"{who}: the gyroscope is declared in rad/s but looks like {likely} "
                                 f"(scale {s:.3g} over {math.degrees(support):.0f}° of tilting); {fix}")
            if s is None and peak > 35.0:
                raise InputError(f"{who}: the gyroscope is declared in rad/s but turns at {peak:.0f} rad/s "
                                 f"({peak * _DEG:.0f}°/s), beyond any human motion and common gyroscope ranges: it "
                                 "looks like deg/s; declare --gyr-unit deg/s")
        out[sid] = row
    return out
