"""The BROAD orientation error metric (Laidig, Caruso, Cereatti, Seel 2021).

``q_err = q_imu ⊗ q_opt*`` (the error expressed in the earth frame); total error
``2 acos|w|``, heading ``2 atan(|z|/|w|)``, inclination ``2 acos sqrt(w² + z²)``;
RMSE over the ``movement`` samples, NaN reference samples ignored.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..rotations import conjugate, from_axis_angle, multiply

__all__ = ["OrientationErrors", "broad_errors", "heading_offset"]


@dataclass(frozen=True)
class OrientationErrors:
    """RMSE in degrees over the scored samples; ``heading_offset_deg`` removed first when aligned."""

    total_deg: float
    heading_deg: float
    inclination_deg: float
    n_samples: int
    heading_offset_deg: float = 0.0


def _err(q_imu: np.ndarray, q_opt: np.ndarray) -> np.ndarray:
    e = multiply(q_imu, conjugate(q_opt))
    return e / np.linalg.norm(e, axis=-1, keepdims=True)


def heading_offset(q_imu: ArrayLike, q_opt: ArrayLike, mask: ArrayLike | None = None) -> float:
    """Constant heading (about the vertical z) between the two earth frames, rad.

    The circular mean of the heading part of ``q_imu ⊗ q_opt*`` over the masked,
    finite samples; ``Rz(-δ) ⊗ q_imu`` removes it. A 6D filter's earth frame has an
    arbitrary heading, so its error is only meaningful after this alignment.
    """
    e = _err(np.asarray(q_imu, float), np.asarray(q_opt, float))
    m = np.all(np.isfinite(e), axis=1) if mask is None else np.asarray(mask, bool) & np.all(np.isfinite(e), axis=1)
    psi = 2 * np.arctan2(e[m, 3], e[m, 0])
    return float(np.arctan2(np.mean(np.sin(psi)), np.mean(np.cos(psi))))


def broad_errors(q_imu: ArrayLike, q_opt: ArrayLike, movement: ArrayLike, align_heading: bool = False) -> OrientationErrors:
    """RMSE of total, heading and inclination error (degrees) over the movement samples.

    Parameters
    ----------
    q_imu : array_like, shape (N, 4)
        Estimated ``q_ENU_IMU``.
    q_opt : array_like, shape (N, 4)
        Reference; NaN rows are skipped.
    movement : array_like of bool, shape (N,)
    align_heading : bool
        Remove the constant heading offset (:func:`heading_offset`) first.
    """
    q_imu = np.asarray(q_imu, float)
    q_opt = np.asarray(q_opt, float)
    mov = np.asarray(movement, bool)
    delta = 0.0
    if align_heading:
        delta = heading_offset(q_imu, q_opt, mov)
        q_imu = multiply(from_axis_angle(np.array([0.0, 0, 1]), -delta), q_imu)
    e = _err(q_imu, q_opt)
    ok = mov & np.all(np.isfinite(e), axis=1)
    e = e[ok]
    total = 2 * np.arccos(np.clip(np.abs(e[:, 0]), 0, 1))
    head = 2 * np.arctan(np.abs(e[:, 3] / e[:, 0]))
    inc = 2 * np.arccos(np.clip(np.sqrt(e[:, 0] ** 2 + e[:, 3] ** 2), 0, 1))
    r = lambda x: float(np.rad2deg(np.sqrt(np.mean(x**2))))  # noqa: E731
    return OrientationErrors(r(total), r(head), r(inc), int(ok.sum()), float(np.rad2deg(delta)))
