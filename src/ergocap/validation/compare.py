"""Error figures between IMU and optical joint angles once the clocks are aligned.

The headline figure is the thesis's (2.3.2, Table 6): the RMSE of the angle *excursion*,
i.e. the RMSE after removing the mean offset between the two curves,
``sqrt(mean((d − mean(d))²))`` with ``d = θ_imu − θ_optical``. It ignores the constant
difference that two different definitions of the segment frames produce in a pure
joint motion, and keeps everything that varies with the motion (gain, cross-talk,
drift, noise).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["AngleComparison", "wrap", "rmse_zero_mean", "on_optical_clock", "compare_angles"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class AngleComparison:
    """One DOF compared over one trial.

    Attributes
    ----------
    rmse_rad : float
        RMSE of the zero-mean difference (the thesis's Table 6 figure).
    offset_rad : float
        Mean difference ``mean(θ_imu − θ_optical)`` that was removed.
    raw_rmse_rad : float
        RMSE without removing the offset.
    correlation : float
        Pearson correlation of the two curves.
    range_optical_rad : float
        5th-95th percentile range of the optical angle (how much the DOF moved).
    n_samples : int
        Samples where both systems have a value.
    """

    rmse_rad: float
    offset_rad: float
    raw_rmse_rad: float
    correlation: float
    range_optical_rad: float
    n_samples: int


def wrap(x: ArrayLike) -> Array:
    """Wrap angles to ``(-π, π]``."""
    x = np.asarray(x, dtype=float)
    return np.pi - np.mod(np.pi - x, 2 * np.pi)


def rmse_zero_mean(a: ArrayLike, b: ArrayLike) -> float:
    """RMSE of ``a − b`` after removing its mean (radians in, radians out).

    Parameters
    ----------
    a, b : array_like, shape (N,)
        Samples at the same instants; pairs with a NaN are skipped.

    Returns
    -------
    float
        NaN if no pair is finite.
    """
    d = wrap(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))
    d = d[np.isfinite(d)]
    if d.size == 0:
        return float("nan")
    # Centre the wrapped differences on their circular mean first, so a mean offset
    # near ±π does not split the samples across the cut.
    c = np.angle(np.mean(np.exp(1j * d)))
    d = wrap(d - c)
    return float(np.sqrt(np.mean((d - d.mean()) ** 2)))


def _unwrap_finite(x: Array) -> Array:
    x = np.asarray(x, dtype=float).copy()
    ok = np.isfinite(x)
    if ok.sum() > 1:
        x[ok] = np.unwrap(x[ok])
    return x


def on_optical_clock(t_imu_s: ArrayLike, x_imu: ArrayLike, t_opt_s: ArrayLike, lag_s: float) -> Array:
    """Interpolate an IMU series at the optical sample times.

    Parameters
    ----------
    t_imu_s, x_imu : array_like, shape (Ni,)
        IMU angle on the IMU clock (radians; unwrapped before interpolation).
    t_opt_s : array_like, shape (No,)
        Optical sample times.
    lag_s : float
        ``t_optical = t_imu + lag_s`` (see :mod:`ergocap.validation.align`).

    Returns
    -------
    numpy.ndarray, shape (No,)
        NaN outside the IMU take and next to IMU gaps.
    """
    t = np.asarray(t_imu_s, dtype=float) + lag_s
    x = _unwrap_finite(np.asarray(x_imu, dtype=float))
    to = np.asarray(t_opt_s, dtype=float)
    ok = np.isfinite(x)
    if ok.sum() < 2:
        return np.full(to.shape, np.nan)
    y = np.interp(to, t[ok], x[ok], left=np.nan, right=np.nan)
    if not ok.all():
        k = np.clip(np.searchsorted(t, to), 1, len(t) - 1)
        y[~(ok[k] & ok[k - 1])] = np.nan
    return wrap(y)


def compare_angles(
    t_imu_s: ArrayLike,
    angles_imu: Mapping[str, ArrayLike],
    t_opt_s: ArrayLike,
    angles_opt: Mapping[str, ArrayLike],
    lag_s: float,
    names: Iterable[str] | None = None,
    trim_s: float = 0.0,
) -> dict[str, AngleComparison]:
    """Compare every DOF present in both systems over their common time span.

    Parameters
    ----------
    t_imu_s : array_like, shape (Ni,)
    angles_imu : mapping of str to array_like, shape (Ni,)
        IMU angles (radians) keyed like ``right_elbow_flexion``.
    t_opt_s : array_like, shape (No,)
    angles_opt : mapping of str to array_like, shape (No,)
        Optical angles (radians) with the same keys.
    lag_s : float
        ``t_optical = t_imu + lag_s``.
    names : iterable of str, optional
        DOFs to compare; all common keys by default.
    trim_s : float
        Seconds dropped at each end of the common span (edge effects of filtering).

    Returns
    -------
    dict of str to AngleComparison
    """
    to = np.asarray(t_opt_s, dtype=float)
    ti = np.asarray(t_imu_s, dtype=float)
    keys = list(names) if names is not None else [k for k in angles_opt if k in angles_imu]
    lo, hi = max(to[0], ti[0] + lag_s) + trim_s, min(to[-1], ti[-1] + lag_s) - trim_s
    keep = (to >= lo) & (to <= hi)
    out: dict[str, AngleComparison] = {}
    for k in keys:
        a = on_optical_clock(ti, angles_imu[k], to, lag_s)[keep]
        b = np.asarray(angles_opt[k], dtype=float)[keep]
        ok = np.isfinite(a) & np.isfinite(b)
        d = wrap(a[ok] - b[ok])
        if d.size < 3:
            out[k] = AngleComparison(*(float("nan"),) * 5, int(d.size))
            continue
        c = float(np.angle(np.mean(np.exp(1j * d))))
        dc = wrap(d - c)
        off = float(wrap(c + dc.mean()))
        bu = _unwrap_finite(b[ok])
        au = bu + wrap(a[ok] - bu)
        r = float(np.corrcoef(au, bu)[0, 1]) if np.std(au) > 0 and np.std(bu) > 0 else float("nan")
        out[k] = AngleComparison(
            rmse_rad=float(np.sqrt(np.mean((dc - dc.mean()) ** 2))),
            offset_rad=off,
            raw_rmse_rad=float(np.sqrt(np.mean(d ** 2))),
            correlation=r,
            range_optical_rad=float(np.subtract(*np.percentile(bu, [95, 5]))),
            n_samples=int(d.size),
        )
    return out
