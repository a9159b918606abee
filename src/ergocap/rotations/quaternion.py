"""Batched unit-quaternion algebra, Hamilton convention, scalar first ``[w, x, y, z]``.

Every function accepts arrays whose *last* axis holds the quaternion (4) or vector (3)
components and broadcasts over all leading axes, so ``(N, 4)`` time series and
``(N, S, 4)`` multi-sensor takes work without loops.

Naming follows ``docs/conventions.md``: ``q_A_B`` is the orientation of frame B in
frame A, it maps vectors from B to A (``v_A = rotate(q_A_B, v_B)``) and compositions
cancel inner letters (``q_A_C = multiply(q_A_B, q_B_C)``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "identity",
    "normalize",
    "multiply",
    "conjugate",
    "rotate",
    "as_matrix",
    "from_matrix",
    "from_axis_angle",
    "from_rotvec",
    "as_rotvec",
    "angle",
    "relative",
    "canonical",
    "slerp",
    "interpolate",
    "angular_velocity_body",
]

Array = NDArray[np.float64]


def _q(q: ArrayLike) -> Array:
    a = np.asarray(q, dtype=float)
    if a.shape[-1] != 4:
        raise ValueError(f"quaternion arrays need a last axis of length 4, got shape {a.shape}")
    return a


def _v(v: ArrayLike) -> Array:
    a = np.asarray(v, dtype=float)
    if a.shape[-1] != 3:
        raise ValueError(f"vector arrays need a last axis of length 3, got shape {a.shape}")
    return a


def identity(shape: tuple[int, ...] | int = ()) -> Array:
    """Identity quaternion(s) ``[1, 0, 0, 0]`` of the given leading shape.

    Parameters
    ----------
    shape : tuple of int or int
        Leading shape; ``()`` gives a single quaternion of shape ``(4,)``.

    Returns
    -------
    numpy.ndarray
        Array of shape ``shape + (4,)``.
    """
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    out = np.zeros(shape + (4,))
    out[..., 0] = 1.0
    return out


def normalize(q: ArrayLike) -> Array:
    """Scale quaternions to unit norm (NaN stays NaN, zero norm becomes NaN).

    Parameters
    ----------
    q : array_like, shape (..., 4)

    Returns
    -------
    numpy.ndarray, shape (..., 4)
    """
    q = _q(q)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, q / n, np.nan)


def multiply(a: ArrayLike, b: ArrayLike) -> Array:
    """Hamilton product ``a ⊗ b`` (broadcasting).

    With the project naming, ``multiply(q_A_B, q_B_C)`` is ``q_A_C``.

    Parameters
    ----------
    a, b : array_like, shape (..., 4)

    Returns
    -------
    numpy.ndarray, shape (..., 4)
    """
    a = _q(a)
    b = _q(b)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    # Written into one output array: on the few-frame chunks of the live path, moveaxis
    # and stack cost more than the arithmetic.
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def conjugate(q: ArrayLike) -> Array:
    """Quaternion conjugate ``q*`` (the inverse of a unit quaternion): ``q_B_A = conjugate(q_A_B)``.

    Parameters
    ----------
    q : array_like, shape (..., 4)

    Returns
    -------
    numpy.ndarray, shape (..., 4)
    """
    q = _q(q)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def rotate(q: ArrayLike, v: ArrayLike) -> Array:
    """Rotate vectors: ``v_A = q_A_B ⊗ v_B ⊗ q_A_B*``.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Unit quaternions ``q_A_B``.
    v : array_like, shape (..., 3)
        Vectors expressed in frame B.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        The same vectors expressed in frame A.
    """
    q = _q(q)
    v = _v(v)
    w = q[..., :1]
    u = q[..., 1:]
    # v' = v + 2w (u x v) + 2 u x (u x v): the expanded sandwich product, no 4-vectors needed.
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def _cross(a: Array, b: Array) -> Array:
    # np.cross (and np.stack) are several times slower than this on small trailing axes.
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def as_matrix(q: ArrayLike) -> Array:
    """Rotation matrices ``R_A_B`` (``v_A = R_A_B @ v_B``) of unit quaternions ``q_A_B``.

    Parameters
    ----------
    q : array_like, shape (..., 4)

    Returns
    -------
    numpy.ndarray, shape (..., 3, 3)
    """
    q = normalize(q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def from_matrix(R: ArrayLike) -> Array:
    """Unit quaternions from rotation matrices (Shepperd's method, numerically stable).

    Parameters
    ----------
    R : array_like, shape (..., 3, 3)
        Proper rotation matrices ``R_A_B``.

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        ``q_A_B`` with ``w >= 0``.
    """
    R = np.asarray(R, dtype=float)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"rotation matrices need shape (..., 3, 3), got {R.shape}")
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    # Four candidate solutions; pick, per element, the one with the largest pivot.
    cand = np.stack(
        [
            np.stack([1 + tr, R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1),
            np.stack([R[..., 2, 1] - R[..., 1, 2], 1 + m00 - m11 - m22, R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0]], -1),
            np.stack([R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0], 1 - m00 + m11 - m22, R[..., 1, 2] + R[..., 2, 1]], -1),
            np.stack([R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1], 1 - m00 - m11 + m22], -1),
        ],
        axis=-2,
    )
    pivots = np.stack([1 + tr, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    k = np.argmax(pivots, axis=-1)
    q = np.take_along_axis(cand, k[..., None, None], axis=-2)[..., 0, :]
    return canonical(normalize(q))


def from_axis_angle(axis: ArrayLike, angle_rad: ArrayLike) -> Array:
    """Quaternion of a rotation by ``angle_rad`` about ``axis`` (right-hand rule).

    Parameters
    ----------
    axis : array_like, shape (..., 3)
        Rotation axis; normalised here.
    angle_rad : array_like, shape (...)
        Rotation angle in radians.

    Returns
    -------
    numpy.ndarray, shape (..., 4)
    """
    axis = _v(axis)
    n = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(n == 0):
        raise ValueError("rotation axis has zero length")
    half = 0.5 * np.asarray(angle_rad, dtype=float)[..., None]
    return np.concatenate([np.cos(half) * np.ones_like(n), np.sin(half) * axis / n], axis=-1)


def from_rotvec(rotvec: ArrayLike) -> Array:
    """Quaternions from rotation vectors (axis times angle in radians).

    Parameters
    ----------
    rotvec : array_like, shape (..., 3)

    Returns
    -------
    numpy.ndarray, shape (..., 4)
    """
    rv = _v(rotvec)
    theta = np.linalg.norm(rv, axis=-1, keepdims=True)
    half = 0.5 * theta
    # sin(θ/2)/θ with its Taylor series near zero, so tiny rotations stay exact.
    small = theta < 1e-6
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(small, 0.5 - theta**2 / 48.0, np.sin(half) / np.where(small, 1.0, theta))
    return np.concatenate([np.cos(half), k * rv], axis=-1)


def as_rotvec(q: ArrayLike) -> Array:
    """Rotation vectors (axis times angle, angle in [0, π]) of unit quaternions.

    Parameters
    ----------
    q : array_like, shape (..., 4)

    Returns
    -------
    numpy.ndarray, shape (..., 3)
    """
    q = canonical(normalize(q))
    w = np.clip(q[..., :1], -1.0, 1.0)
    u = q[..., 1:]
    s = np.linalg.norm(u, axis=-1, keepdims=True)
    theta = 2.0 * np.arctan2(s, w)
    small = s < 1e-9
    with np.errstate(invalid="ignore", divide="ignore"):
        # theta/s -> 2/w as s -> 0 (w is ~1 there after canonicalisation).
        k = np.where(small, 2.0 / np.where(small, w, 1.0), theta / np.where(small, 1.0, s))
    return k * u


def angle(q: ArrayLike) -> Array:
    """Rotation angle in radians, in ``[0, π]``, of unit quaternions.

    Parameters
    ----------
    q : array_like, shape (..., 4)

    Returns
    -------
    numpy.ndarray, shape (...)
    """
    q = normalize(q)
    return 2.0 * np.arctan2(np.linalg.norm(q[..., 1:], axis=-1), np.abs(q[..., 0]))


def relative(q_A_B: ArrayLike, q_A_C: ArrayLike) -> Array:
    """``q_B_C = q_A_B* ⊗ q_A_C``: orientation of C relative to B.

    Parameters
    ----------
    q_A_B, q_A_C : array_like, shape (..., 4)

    Returns
    -------
    numpy.ndarray, shape (..., 4)
    """
    return multiply(conjugate(q_A_B), q_A_C)


def canonical(q: ArrayLike) -> Array:
    """Pick the sign of each quaternion so that ``w >= 0`` (``q`` and ``-q`` are one rotation).

    Parameters
    ----------
    q : array_like, shape (..., 4)

    Returns
    -------
    numpy.ndarray, shape (..., 4)
    """
    q = _q(q)
    return np.where(q[..., :1] < 0, -q, q)


def slerp(q0: ArrayLike, q1: ArrayLike, t: ArrayLike) -> Array:
    """Spherical linear interpolation from ``q0`` (t=0) to ``q1`` (t=1) along the short arc.

    Parameters
    ----------
    q0, q1 : array_like, shape (..., 4)
    t : array_like, shape (...)
        Interpolation fraction.

    Returns
    -------
    numpy.ndarray, shape (..., 4)
    """
    q0 = normalize(q0)
    q1 = normalize(q1)
    t = np.asarray(t, dtype=float)[..., None]
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)
    d = np.abs(d)
    omega = np.arccos(np.clip(d, -1.0, 1.0))
    so = np.sin(omega)
    close = so < 1e-9
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(close, 1.0 - t, np.sin((1.0 - t) * omega) / np.where(close, 1.0, so))
        b = np.where(close, t, np.sin(t * omega) / np.where(close, 1.0, so))
    return normalize(a * q0 + b * q1)


def interpolate(time_s: ArrayLike, q: ArrayLike, new_time_s: ArrayLike) -> Array:
    """Resample a quaternion series at new times by slerp (NaN outside the span).

    Parameters
    ----------
    time_s : array_like, shape (N,)
        Increasing sample times of ``q``.
    q : array_like, shape (N, ..., 4)
        Time-first quaternion series.
    new_time_s : array_like, shape (M,)
        Times at which to evaluate.

    Returns
    -------
    numpy.ndarray, shape (M, ..., 4)
    """
    t = np.asarray(time_s, dtype=float)
    q = _q(q)
    tn = np.asarray(new_time_s, dtype=float)
    if t.ndim != 1 or t.shape[0] != q.shape[0]:
        raise ValueError("time_s must be 1-D with one entry per quaternion sample")
    if t.shape[0] < 2:
        raise ValueError("interpolation needs at least two samples")
    idx = np.clip(np.searchsorted(t, tn, side="right") - 1, 0, t.shape[0] - 2)
    frac = (tn - t[idx]) / (t[idx + 1] - t[idx])
    frac = frac.reshape(frac.shape + (1,) * (q.ndim - 2))
    out = slerp(q[idx], q[idx + 1], frac)
    outside = (tn < t[0] - 1e-12) | (tn > t[-1] + 1e-12)
    out[outside] = np.nan
    return out


def angular_velocity_body(q: ArrayLike, dt_s: float | ArrayLike) -> Array:
    """Angular velocity in the moving frame from consecutive orientations.

    For ``q = q_E_B(t)`` this returns ``ω_B`` at the midpoints, from
    ``q_E_B(t)* ⊗ q_E_B(t+1)`` (thesis ch. 2, Eq. 11, with the exact log map instead of
    the small-angle ``2 Im(·)``).

    Parameters
    ----------
    q : array_like, shape (N, ..., 4)
        Time-first orientation series.
    dt_s : float or array_like, shape (N-1,)
        Sample interval(s) in seconds.

    Returns
    -------
    numpy.ndarray, shape (N-1, ..., 3)
        Angular velocity in rad/s expressed in the moving frame B.
    """
    q = _q(q)
    dq = multiply(conjugate(q[:-1]), q[1:])
    dt = np.asarray(dt_s, dtype=float)
    dt = dt.reshape(dt.shape + (1,) * (q.ndim - dt.ndim)) if dt.ndim else dt
    return as_rotvec(dq) / dt
