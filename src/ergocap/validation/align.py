"""Time alignment of two unsynchronised recordings of the same movement.

The IMU and optical systems start at different moments and run for different
durations. The lag is found by cross-correlating a signal both systems measure without
any calibration: the **angular speed** ``|ω|`` of one body segment. It does not depend
on the sensor-to-segment rotation (a constant rotation leaves ``|ω|`` unchanged) nor on
either system's world frame, so it can align recordings before any calibration exists.
Optionally the lag is refined on a joint angle itself (:func:`refine_lag`).

Sign convention used throughout: ``lag_s`` is the time to **add to the IMU clock to get
the optical clock**, ``t_optical = t_imu + lag_s``; equivalently the optical signal is the
IMU signal delayed by ``lag_s``: ``b(t) ≈ a(t − lag_s)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import butter, fftconvolve, sosfiltfilt

from ..rotations import angular_velocity_body, normalize

__all__ = [
    "LagEstimate",
    "angular_speed",
    "resample",
    "normalized_xcorr",
    "estimate_lag",
    "align_by_angular_speed",
    "refine_lag",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class LagEstimate:
    """Result of a lag search.

    Attributes
    ----------
    lag_s : float
        ``t_b = t_a + lag_s`` (for the IMU/optical pair: ``t_optical = t_imu + lag_s``).
    correlation : float
        Pearson correlation of the two signals over their overlap at that lag (the
        peak of the normalised cross-correlation): near 1 for a clean match.
    second_peak : float
        Highest correlation at least ``min_separation_s`` away from the chosen peak;
        a value close to ``correlation`` means the match is ambiguous (periodic motion).
    overlap_s : float
        Duration over which the signals overlap at that lag.
    rate_hz : float
        Common rate the signals were compared at.
    """

    lag_s: float
    correlation: float
    second_peak: float
    overlap_s: float
    rate_hz: float


def _fill_nan(x: Array) -> Array:
    """Linear interpolation over NaN runs (ends held); all-NaN stays NaN."""
    x = np.asarray(x, dtype=float).copy()
    ok = np.isfinite(x)
    if ok.all() or not ok.any():
        return x
    idx = np.arange(len(x))
    x[~ok] = np.interp(idx[~ok], idx[ok], x[ok])
    return x


def angular_speed(q: ArrayLike, time_s: ArrayLike, lowpass_hz: float | None = 6.0) -> tuple[Array, Array]:
    """Angular speed ``|ω|`` of a body from its orientation series.

    Parameters
    ----------
    q : array_like, shape (N, 4)
        Orientation ``q_E_B`` (any fixed world frame E); NaN rows are gaps.
    time_s : array_like, shape (N,)
        Sample times.
    lowpass_hz : float or None
        Zero-lag 2nd-order Butterworth low-pass applied to the speed (marker noise is
        amplified by differentiation); ``None`` to skip.

    Returns
    -------
    t_mid_s : numpy.ndarray, shape (N-1,)
        Midpoints of consecutive samples.
    speed_rad_s : numpy.ndarray, shape (N-1,)
        ``|ω|`` in rad/s; gaps are bridged by linear interpolation.
    """
    q = normalize(q)
    t = np.asarray(time_s, dtype=float)
    if q.shape[0] != t.shape[0] or q.shape[0] < 3:
        raise ValueError(f"need matching q (N, 4) and time_s (N,) with N >= 3, got {q.shape} and {t.shape}")
    w = angular_velocity_body(q, np.diff(t))
    s = _fill_nan(np.linalg.norm(w, axis=-1))
    tm = 0.5 * (t[1:] + t[:-1])
    if lowpass_hz is not None and np.all(np.isfinite(s)):
        fs = 1.0 / float(np.median(np.diff(t)))
        if lowpass_hz < 0.5 * fs and len(s) > 12:
            sos = butter(2, lowpass_hz / (0.5 * fs), output="sos")
            s = sosfiltfilt(sos, s)
    return tm, s


def resample(t_s: ArrayLike, x: ArrayLike, rate_hz: float, t0_s: float | None = None, t1_s: float | None = None) -> tuple[Array, Array]:
    """Linear resampling of a scalar series onto a uniform grid.

    Parameters
    ----------
    t_s, x : array_like, shape (N,)
    rate_hz : float
    t0_s, t1_s : float, optional
        Grid span; the series' span by default.

    Returns
    -------
    grid_s, x_grid : numpy.ndarray
        NaN outside the series or where the neighbouring samples are NaN.
    """
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(x, dtype=float)
    a = t[0] if t0_s is None else t0_s
    b = t[-1] if t1_s is None else t1_s
    n = int(np.floor((b - a) * rate_hz + 1e-9)) + 1
    g = a + np.arange(n) / rate_hz
    ok = np.isfinite(x)
    y = np.interp(g, t[ok], x[ok], left=np.nan, right=np.nan) if ok.sum() >= 2 else np.full(n, np.nan)
    # Do not bridge gaps of the input: mark grid points whose bracketing input sample is NaN.
    if not ok.all():
        k = np.clip(np.searchsorted(t, g), 1, len(t) - 1)
        bad = ~(ok[k] & ok[k - 1])
        y[bad] = np.nan
    return g, y


def normalized_xcorr(a: ArrayLike, b: ArrayLike, min_overlap: int) -> tuple[NDArray[np.int64], Array, NDArray[np.int64]]:
    """Overlap-normalised cross-correlation of two uniformly sampled series.

    For each integer shift ``k`` (``b[i + k]`` against ``a[i]``), the Pearson correlation
    over the samples where both exist. Computing it over the overlap only (not the
    zero-padded full length) keeps signals of different lengths comparable.

    Parameters
    ----------
    a, b : array_like, shape (Na,), (Nb,)
        Finite series (fill gaps first).
    min_overlap : int
        Shifts with fewer overlapping samples are not evaluated (NaN).

    Returns
    -------
    shifts : numpy.ndarray of int
        From ``-(Na-1)`` to ``Nb-1``.
    r : numpy.ndarray
        Correlation per shift (NaN where the overlap is too short or flat).
    overlap : numpy.ndarray of int
        Overlap length per shift.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    na, nb = len(a), len(b)
    shifts = np.arange(-(na - 1), nb)
    # Σ a[i] b[i+k] over the overlap, via a full correlation.
    sab = fftconvolve(b, a[::-1], mode="full")  # index j ↔ shift k = j - (na - 1)
    ca = np.concatenate([[0.0], np.cumsum(a)])
    ca2 = np.concatenate([[0.0], np.cumsum(a * a)])
    cb = np.concatenate([[0.0], np.cumsum(b)])
    cb2 = np.concatenate([[0.0], np.cumsum(b * b)])
    # For shift k: i runs over max(0, -k) .. min(na, nb - k) - 1, and b index i + k.
    i0 = np.maximum(0, -shifts)
    i1 = np.minimum(na, nb - shifts)
    n = np.maximum(i1 - i0, 0)
    sa = ca[i1] - ca[i0]
    sa2 = ca2[i1] - ca2[i0]
    sb = cb[i1 + shifts] - cb[i0 + shifts]
    sb2 = cb2[i1 + shifts] - cb2[i0 + shifts]
    with np.errstate(invalid="ignore", divide="ignore"):
        cov = sab - sa * sb / n
        va = sa2 - sa * sa / n
        vb = sb2 - sb * sb / n
        r = cov / np.sqrt(va * vb)
    r[(n < max(min_overlap, 3)) | ~(va > 1e-12 * np.maximum(n, 1)) | ~(vb > 1e-12 * np.maximum(n, 1))] = np.nan
    return shifts, r, n


def _parabolic(r: Array, k: int) -> float:
    if 0 < k < len(r) - 1 and np.all(np.isfinite(r[k - 1:k + 2])):
        y0, y1, y2 = r[k - 1], r[k], r[k + 1]
        den = y0 - 2 * y1 + y2
        if den < 0:
            return float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5))
    return 0.0


def _pick(shifts: Array, r: Array, n: Array, rate_hz: float, min_separation_s: float) -> LagEstimate:
    if not np.any(np.isfinite(r)):
        raise ValueError("no lag with enough overlap to correlate; are the signals long enough?")
    k = int(np.nanargmax(r))
    frac = _parabolic(r, k)
    lag_samples = shifts[k] + frac
    far = np.abs(shifts - shifts[k]) >= min_separation_s * rate_hz
    second = float(np.nanmax(r[far])) if np.any(far & np.isfinite(r)) else float("nan")
    # b[i + k] ≈ a[i]  ⇒  b(t) ≈ a(t − k/f): b lags a by k samples.
    return LagEstimate(
        lag_s=float(lag_samples / rate_hz), correlation=float(r[k]), second_peak=second,
        overlap_s=float(n[k] / rate_hz), rate_hz=float(rate_hz),
    )


def estimate_lag(
    t_a_s: ArrayLike,
    a: ArrayLike,
    t_b_s: ArrayLike,
    b: ArrayLike,
    rate_hz: float = 100.0,
    max_lag_s: float | None = None,
    min_overlap_fraction: float = 0.5,
    min_separation_s: float = 1.0,
) -> LagEstimate:
    """Lag between two scalar series of the same quantity on unrelated clocks.

    Parameters
    ----------
    t_a_s, a : array_like
        First series (the IMU) on its own clock.
    t_b_s, b : array_like
        Second series (the optical system) on its own clock.
    rate_hz : float
        Common rate both are resampled to.
    max_lag_s : float, optional
        Only lags with ``|lag_s| <= max_lag_s`` are considered.
    min_overlap_fraction : float
        Minimum overlap, as a fraction of the shorter series, for a lag to count.
    min_separation_s : float
        Distance from the peak beyond which the second-highest peak is reported.

    Returns
    -------
    LagEstimate
        ``t_b = t_a + lag_s``.
    """
    ga, ya = resample(t_a_s, a, rate_hz)
    gb, yb = resample(t_b_s, b, rate_hz)
    ya, yb = _fill_nan(ya), _fill_nan(yb)
    if not (np.all(np.isfinite(ya)) and np.all(np.isfinite(yb))):
        raise ValueError("a series is entirely missing")
    min_ov = int(min_overlap_fraction * min(len(ya), len(yb)))
    shifts, r, n = normalized_xcorr(ya, yb, min_ov)
    # Grid origins differ: sample i of a is at ga[0] + i/f, sample i+k of b at gb[0] + (i+k)/f.
    # b(gb0 + (i+k)/f) ≈ a(ga0 + i/f)  ⇒  lag = gb0 − ga0 + k/f.
    if max_lag_s is not None:
        lag_all = gb[0] - ga[0] + shifts / rate_hz
        r = np.where(np.abs(lag_all) <= max_lag_s, r, np.nan)
    est = _pick(shifts, r, n, rate_hz, min_separation_s)
    return LagEstimate(est.lag_s + (gb[0] - ga[0]), est.correlation, est.second_peak, est.overlap_s, est.rate_hz)


def align_by_angular_speed(
    t_imu_s: ArrayLike,
    q_imu: Sequence[ArrayLike] | ArrayLike,
    t_opt_s: ArrayLike,
    q_opt: Sequence[ArrayLike] | ArrayLike,
    rate_hz: float = 100.0,
    lowpass_hz: float | None = 6.0,
    max_lag_s: float | None = None,
    min_overlap_fraction: float = 0.5,
) -> LagEstimate:
    """Lag between IMU and optical takes from the angular speed of the same segment(s).

    With several segments, their overlap-normalised correlation curves are averaged and
    the peak of the average is taken (segments that barely move add little).

    Parameters
    ----------
    t_imu_s : array_like, shape (Ni,)
    q_imu : array_like, shape (Ni, 4), or a sequence of them
        IMU orientations ``q_ECS_TRF`` of the segment(s) (no calibration needed).
    t_opt_s : array_like, shape (No,)
    q_opt : array_like, shape (No, 4), or a sequence of them
        Optical orientations ``q_GCS_BCS`` of the same segment(s), same order.
    rate_hz, lowpass_hz, max_lag_s, min_overlap_fraction
        See :func:`estimate_lag` and :func:`angular_speed`.

    Returns
    -------
    LagEstimate
        ``t_optical = t_imu + lag_s``.
    """
    qi = [np.asarray(q_imu)] if np.ndim(q_imu) == 2 else [np.asarray(x) for x in q_imu]
    qo = [np.asarray(q_opt)] if np.ndim(q_opt) == 2 else [np.asarray(x) for x in q_opt]
    if len(qi) != len(qo):
        raise ValueError(f"{len(qi)} IMU segments but {len(qo)} optical segments")
    curves = []
    for a, b in zip(qi, qo):
        ta, sa = angular_speed(a, t_imu_s, lowpass_hz)
        tb, sb = angular_speed(b, t_opt_s, lowpass_hz)
        ga, ya = resample(ta, sa, rate_hz)
        gb, yb = resample(tb, sb, rate_hz)
        ya, yb = _fill_nan(ya), _fill_nan(yb)
        min_ov = int(min_overlap_fraction * min(len(ya), len(yb)))
        shifts, r, n = normalized_xcorr(ya, yb, min_ov)
        curves.append((shifts, r, n, gb[0] - ga[0]))
    shifts, _, n, off = curves[0]
    if len(curves) > 1:
        with np.errstate(invalid="ignore"):
            stack = np.stack([c[1] for c in curves])
            cnt = np.sum(np.isfinite(stack), axis=0)
            r = np.where(cnt > 0, np.nansum(stack, axis=0) / np.maximum(cnt, 1), np.nan)
    else:
        r = curves[0][1]
    if max_lag_s is not None:
        r = np.where(np.abs(off + shifts / rate_hz) <= max_lag_s, r, np.nan)
    est = _pick(shifts, r, n, rate_hz, 1.0)
    return LagEstimate(est.lag_s + off, est.correlation, est.second_peak, est.overlap_s, est.rate_hz)


def refine_lag(
    t_imu_s: ArrayLike,
    x_imu: ArrayLike,
    t_opt_s: ArrayLike,
    x_opt: ArrayLike,
    lag0_s: float,
    search_s: float = 0.25,
    rate_hz: float = 240.0,
) -> LagEstimate:
    """Refine a lag on a second signal (a joint angle) within ``lag0_s ± search_s``.

    The angle from the IMU depends on the calibration, the optical one on the marker
    model, so their offset and gain may differ; the Pearson correlation ignores both.

    Parameters
    ----------
    t_imu_s, x_imu, t_opt_s, x_opt : array_like
        The same joint angle from both systems (radians), on their own clocks.
    lag0_s : float
        Starting lag (``t_optical = t_imu + lag0_s``).
    search_s : float
        Half-width of the search window.
    rate_hz : float
        Comparison rate (higher than the source rates for sub-sample resolution).

    Returns
    -------
    LagEstimate
    """
    ga, ya = resample(t_imu_s, x_imu, rate_hz)
    gb, yb = resample(t_opt_s, x_opt, rate_hz)
    ya, yb = _fill_nan(ya), _fill_nan(yb)
    shifts, r, n = normalized_xcorr(ya, yb, int(0.3 * min(len(ya), len(yb))))
    off = gb[0] - ga[0]
    lag_all = off + shifts / rate_hz
    r = np.where(np.abs(lag_all - lag0_s) <= search_s, r, np.nan)
    e = _pick(shifts, r, n, rate_hz, search_s)
    return LagEstimate(e.lag_s + off, e.correlation, e.second_peak, e.overlap_s, e.rate_hz)
