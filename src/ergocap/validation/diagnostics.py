"""Diagnostics that separate calibration error from everything else.

:func:`hand_eye` finds, for one segment over one aligned take, the constant rotations
that best explain the optical orientation from the IMU orientation,

    q_GCS_BCS(t) ≈ q_GCS_ECS ⊗ q_ECS_TRF(t) ⊗ q_TRF_BCS,

(the "AX = XB" hand-eye problem). ``q_TRF_BCS`` is then the sensor-to-segment rotation
that makes the IMU reproduce the *optical* segment frame exactly — an oracle
calibration — and the residual is what no calibration can remove: soft-tissue and
marker artefacts, IMU orientation error (heading drift) and residual time misalignment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..rotations import angle, angular_velocity_body, conjugate, from_matrix, markley_mean, multiply, normalize
from .compare import on_optical_clock

__all__ = ["HandEye", "hand_eye", "quaternions_on_optical_clock"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class HandEye:
    """Result of :func:`hand_eye`.

    Attributes
    ----------
    q_TRF_BCS : numpy.ndarray, shape (4,)
        Oracle sensor-to-segment rotation (optical segment frame in the IMU case).
    q_GCS_ECS : numpy.ndarray, shape (4,)
        IMU earth frame in the lab frame.
    residual_rad : numpy.ndarray, shape (N,)
        Angle of ``q_GCS_BCS(t)* ⊗ q_GCS_ECS ⊗ q_ECS_TRF(t) ⊗ q_TRF_BCS`` per sample.
    rms_rad : float
        RMS of the residual.
    """

    q_TRF_BCS: Array
    q_GCS_ECS: Array
    residual_rad: Array
    rms_rad: float


def quaternions_on_optical_clock(t_imu_s: ArrayLike, q: ArrayLike, t_opt_s: ArrayLike, lag_s: float) -> Array:
    """Component-wise interpolation of a (sign-continuous) quaternion series at optical times.

    Adequate between samples 8 ms apart; renormalised. NaN outside the IMU take.
    """
    q = normalize(q).copy()
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    out = np.stack([on_optical_clock(t_imu_s, q[:, k], t_opt_s, lag_s) for k in range(4)], axis=-1)
    # on_optical_clock wraps to (-π, π]; quaternion components lie in [-1, 1], untouched.
    return normalize(out)


def _kabsch(a: Array, b: Array) -> Array:
    """Rotation R minimising Σ|a_i − R b_i|²."""
    H = b.T @ a
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    return Vt.T @ np.diag([1.0, 1.0, d]) @ U.T


def hand_eye(q_ECS_TRF: ArrayLike, q_GCS_BCS: ArrayLike, dt_s: float, iterations: int = 20) -> HandEye:
    """Constant rotations relating IMU and optical orientations of one segment.

    Parameters
    ----------
    q_ECS_TRF : array_like, shape (N, 4)
        IMU orientation, already on the optical clock (:func:`quaternions_on_optical_clock`).
    q_GCS_BCS : array_like, shape (N, 4)
        Optical segment orientation at the same instants.
    dt_s : float
        Sample interval.
    iterations : int
        Alternating Markley-mean refinements after the angular-velocity initialisation.

    Returns
    -------
    HandEye
    """
    A = normalize(q_ECS_TRF)
    B = normalize(q_GCS_BCS)
    ok = np.all(np.isfinite(A), axis=-1) & np.all(np.isfinite(B), axis=-1)
    A, B = A[ok], B[ok]
    # Initialise X from body angular velocities: ω_TRF = R_TRF_BCS ω_BCS.
    wa = angular_velocity_body(A, dt_s)
    wb = angular_velocity_body(B, dt_s)
    fast = np.linalg.norm(wb, axis=-1) > np.percentile(np.linalg.norm(wb, axis=-1), 50)
    X = from_matrix(_kabsch(wa[fast], wb[fast]))
    for _ in range(iterations):
        Y = markley_mean(multiply(B, conjugate(multiply(A, X))))
        X = markley_mean(multiply(conjugate(multiply(Y, A)), B))
    Y = markley_mean(multiply(B, conjugate(multiply(A, X))))
    res = angle(multiply(conjugate(B), multiply(multiply(Y, A), X)))
    full = np.full(ok.shape, np.nan)
    full[ok] = res
    return HandEye(q_TRF_BCS=X, q_GCS_ECS=Y, residual_rad=full, rms_rad=float(np.sqrt(np.mean(res ** 2))))


def heading_and_tilt(q: ArrayLike) -> tuple[Array, Array]:
    """Split rotations of a z-up frame into heading (about z) and inclination.

    Uses the BROAD decomposition: heading ``2 atan2(z, w)``, inclination
    ``2 acos(sqrt(w² + z²))``.

    Parameters
    ----------
    q : array_like, shape (..., 4)

    Returns
    -------
    heading_rad, inclination_rad : numpy.ndarray, shape (...)
        Heading wrapped to ``(-π, π]``.
    """
    q = normalize(q)
    w, z = q[..., 0], q[..., 3]
    head = 2.0 * np.arctan2(z, w)
    head = np.pi - np.mod(np.pi - head, 2 * np.pi)
    incl = 2.0 * np.arccos(np.clip(np.sqrt(w * w + z * z), 0.0, 1.0))
    return head, incl


def earth_frames(q_ECS_TRF: ArrayLike, q_GCS_BCS: ArrayLike, q_TRF_BCS: ArrayLike) -> Array:
    """``q_GCS_ECS`` of one sensor given its (oracle) sensor-to-segment rotation.

    The Markley mean over the take of ``q_GCS_BCS ⊗ (q_ECS_TRF ⊗ q_TRF_BCS)*``.

    Parameters
    ----------
    q_ECS_TRF : array_like, shape (N, 4)
        IMU orientation on the optical clock.
    q_GCS_BCS : array_like, shape (N, 4)
        Optical segment orientation.
    q_TRF_BCS : array_like, shape (4,)

    Returns
    -------
    numpy.ndarray, shape (4,)
    """
    Y = multiply(normalize(q_GCS_BCS), conjugate(multiply(normalize(q_ECS_TRF), q_TRF_BCS)))
    ok = np.all(np.isfinite(Y), axis=-1)
    return markley_mean(Y[ok])
