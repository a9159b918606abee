"""Euler / Cardan angle decomposition for all 12 axis sequences.

Sequence strings follow scipy: **upper case is intrinsic** (rotations about the axes of
the moving frame, each one after the previous: ``"ZXY"`` = first about z, then about
the new x, then about the newest y, so ``q = Rz(a) ⊗ Rx(b) ⊗ Ry(c)``), **lower case is
extrinsic** (about the fixed axes: ``"zxy"`` gives ``q = Ry(c) ⊗ Rx(b) ⊗ Rz(a)``).
Joint-coordinate-system angles (Grood & Suntay, ISB) are intrinsic sequences.

The decomposition is the direct quaternion method of Bernardes & Viollet (2022,
PLoS ONE 17(11): e0276302), which needs no matrix and handles every sequence with one
code path. At gimbal lock the third angle is set to zero.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .quaternion import from_axis_angle, multiply, normalize

__all__ = ["as_euler", "from_euler", "SEQUENCES"]

SEQUENCES = tuple(
    s
    for s in ("xyz", "xzy", "yxz", "yzx", "zxy", "zyx", "xyx", "xzx", "yxy", "yzy", "zxz", "zyz")
)
_AXIS = {"x": 0, "y": 1, "z": 2}


def _parse(seq: str) -> tuple[list[int], bool]:
    if len(seq) != 3 or not (seq.isupper() or seq.islower()):
        raise ValueError(f"Euler sequence must be 3 letters, all upper (intrinsic) or all lower (extrinsic); got {seq!r}")
    low = seq.lower()
    if low not in SEQUENCES:
        raise ValueError(f"unknown Euler sequence {seq!r}; expected one of {SEQUENCES} (upper case for intrinsic)")
    return [_AXIS[c] for c in low], seq.isupper()


def from_euler(seq: str, angles_rad: ArrayLike) -> NDArray[np.float64]:
    """Quaternions from Euler angles.

    Parameters
    ----------
    seq : str
        Axis sequence, e.g. ``"ZXY"`` (intrinsic) or ``"zxy"`` (extrinsic).
    angles_rad : array_like, shape (..., 3)
        The three angles in radians, in the order of ``seq``.

    Returns
    -------
    numpy.ndarray, shape (..., 4)
    """
    axes, intrinsic = _parse(seq)
    a = np.asarray(angles_rad, dtype=float)
    if a.shape[-1] != 3:
        raise ValueError(f"angles need a last axis of length 3, got {a.shape}")
    eye = np.eye(3)
    qs = [from_axis_angle(eye[ax], a[..., i]) for i, ax in enumerate(axes)]
    if intrinsic:
        return normalize(multiply(multiply(qs[0], qs[1]), qs[2]))
    return normalize(multiply(multiply(qs[2], qs[1]), qs[0]))


def as_euler(q: ArrayLike, seq: str) -> NDArray[np.float64]:
    """Decompose quaternions into Euler angles.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Unit quaternions ``[w, x, y, z]``.
    seq : str
        Axis sequence, upper case intrinsic, lower case extrinsic.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        Angles in radians in the order of ``seq``. The first and third lie in
        ``(-π, π]``; the second in ``[-π/2, π/2]`` for Tait-Bryan sequences and
        ``[0, π]`` for proper Euler sequences. NaN quaternions give NaN angles.
    """
    axes, intrinsic = _parse(seq)
    q = normalize(q)
    if intrinsic:
        # An intrinsic sequence equals the reversed extrinsic one with angles reversed.
        axes = axes[::-1]
    i, j, k = axes
    proper = i == k
    if proper:
        k = 3 - i - j
    sign = (i - j) * (j - k) * (k - i) // 2  # Levi-Civita symbol of (i, j, k)
    w = q[..., 0]
    v = [q[..., 1], q[..., 2], q[..., 3]]
    if proper:
        a, b, c, d = w, v[i], v[j], v[k] * sign
    else:
        a, b, c, d = w - v[j], v[i] + v[k] * sign, v[j] + w, v[k] * sign - v[i]
    theta2 = 2.0 * np.arctan2(np.hypot(c, d), np.hypot(a, b))
    half_sum = np.arctan2(b, a)
    half_diff = np.arctan2(d, c)
    eps = 1e-7
    lock0 = np.abs(theta2) <= eps
    lockpi = np.abs(theta2 - np.pi) <= eps
    theta1 = half_sum - half_diff
    theta3 = half_sum + half_diff
    # Gimbal lock: the first and third axes coincide and only θ1+θ3 (at 0) or θ3-θ1 (at π)
    # is defined. Like scipy, the last angle of the *requested* sequence is set to zero:
    # θ3 for extrinsic, θ1 here for intrinsic (the order is reversed below).
    lock = lock0 | lockpi
    if intrinsic:
        theta3 = np.where(lock0, 2.0 * half_sum, np.where(lockpi, 2.0 * half_diff, theta3))
        theta1 = np.where(lock, 0.0, theta1)
    else:
        theta1 = np.where(lock0, 2.0 * half_sum, np.where(lockpi, -2.0 * half_diff, theta1))
        theta3 = np.where(lock, 0.0, theta3)
    if not proper:
        theta3 = theta3 * sign
        theta2 = theta2 - np.pi / 2
    out = np.stack([theta1, theta2, theta3], axis=-1)
    if intrinsic:
        out = out[..., ::-1]
    # Wrap to (-pi, pi].
    out = np.where(out <= -np.pi, out + 2 * np.pi, out)
    out = np.where(out > np.pi, out - 2 * np.pi, out)
    return out
