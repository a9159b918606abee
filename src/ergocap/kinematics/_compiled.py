"""The motion kernel compiled with numba: :func:`ergocap.kinematics.solve` frame by frame in one loop.

Same equations, same order of operations, as the array form in ``motion.py`` (Eq. 2, 14,
15, 16), which stays the reference: ``tests/kinematics/test_compiled.py`` holds the two to
1e-12 (they differ by rounding only). Why a compiled loop: a 17-IMU frame is ~3 kflop and
48 two-argument arc tangents; as numpy array passes each flop is a pass over memory and
``np.arctan2``/``np.hypot`` cost 23-26 ns per element (glibc, not vectorised) — 2 µs per
frame in the arc tangents alone, a ceiling of ~500 k frames per CPU second. Here a frame
stays in registers, ``hypot`` of unit-quaternion components is ``sqrt(a² + b²)`` and the
arc tangent is Cephes' ``atan`` (rational approximation after range reduction, relative
error ≤ 2e-16) with ``atan2``'s quadrant and signed-zero rules.

numba is optional (extras ``fast`` and ``cobot``) and imported only when this kernel is
first needed (:func:`kernel`): its import costs ~0.5 CPU s, more than the array form
needs for a short take (see ``motion.COMPILED_MIN_QUATERNIONS``).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

_PIO2 = math.pi / 2
_PIO4 = math.pi / 4
_T3P8 = 2.41421356237309504880  # tan(3π/8)
_MOREBITS = 6.123233995736765886130e-17  # π/2 - float(π/2)
_P = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
      -1.228866684490136173410e2, -6.485021904942025371773e1)
_Q = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
      4.853903996359136964868e2, 1.945506571482613964425e2)


def _atan2(y: float, x: float) -> float:
    """``atan2`` as libm's to 4e-16: Cephes' ``atan`` of ``|y|/|x|``, then the half-plane and sign.

    Written without branches on the data (selects): the range reduction of Cephes'
    ``atan`` (ratio ≤ 0.66, ≤ tan(3π/8), above) picks its numerator and denominator from
    ``|y|`` and ``|x|`` directly, so one division does all three cases. ``atan2(y, x)`` is
    ``±A`` for ``x ≥ +0`` and ``±(π - A)`` for ``x ≤ -0`` with ``A = atan(|y|/|x|)`` and the
    sign of ``y``, which gives libm's signed zeros and ±π; ``(±0, ±0)`` takes ``A = 0``.
    """
    ay, ax = abs(y), abs(x)
    big = ay > _T3P8 * ax
    mid = ay > 0.66 * ax
    num = -ax if big else (ay - ax if mid else ay)
    den = ay if big else (ay + ax if mid else ax)
    base = _PIO2 if big else (_PIO4 if mid else 0.0)
    more = _MOREBITS if big else (0.5 * _MOREBITS if mid else 0.0)
    r = num / den if den != 0.0 else 0.0
    z = r * r
    p = (((_P[0] * z + _P[1]) * z + _P[2]) * z + _P[3]) * z + _P[4]
    q = ((((z + _Q[0]) * z + _Q[1]) * z + _Q[2]) * z + _Q[3]) * z + _Q[4]
    a = base + (r * (z * p / q) + r + more)
    return math.copysign(math.pi - a if math.copysign(1.0, x) < 0.0 else a, y)


def _wrap(th: float) -> float:
    """Into (-π, π], as as_euler."""
    if th <= -math.pi:
        th = th + 2 * math.pi
    if th > math.pi:
        th = th - 2 * math.pi
    return th


def _qmul(aw, ax, ay, az, bw, bx, by, bz):  # noqa: ANN001, ANN202 - compiled scalars
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def _rotate(w, ux, uy, uz, vx, vy, vz):  # noqa: ANN001, ANN202
    # v' = v + 2w (u x v) + 2 u x (u x v), as rotations.rotate
    tx = 2.0 * (uy * vz - uz * vy)
    ty = 2.0 * (uz * vx - ux * vz)
    tz = 2.0 * (ux * vy - uy * vx)
    return (vx + w * tx + (uy * tz - uz * ty),
            vy + w * ty + (uz * tx - ux * tz),
            vz + w * tz + (ux * ty - uy * tx))


def _solve(q, A, B, jp, jc, jB, eul_axes, dof_j, dof_i, dof_sign, seg_parent, offsets, path_ptr, path_idx,
           point_seg, point_off, qv, ang, pos):  # noqa: ANN001, ANN202
    N, K = q.shape[0], q.shape[1]
    J = jp.shape[0]
    P = point_seg.shape[0]
    eul = np.empty((J, 3))
    rot = np.empty((K, 3))
    gap = np.empty(K, np.bool_)
    origin = np.empty((K, 3))
    ogap = np.empty(K, np.bool_)
    aw, ax, ay, az = A[0], A[1], A[2], A[3]
    for n in range(N):
        # Eq. 2, 15: q_VCS_BCS = q_VCS_ECS ⊗ q_ECS_TRF ⊗ q_TRF_BCS
        for k in range(K):
            t = _qmul(aw, ax, ay, az, q[n, k, 0], q[n, k, 1], q[n, k, 2], q[n, k, 3])
            r = _qmul(t[0], t[1], t[2], t[3], B[k, 0], B[k, 1], B[k, 2], B[k, 3])
            qv[n, k, 0], qv[n, k, 1], qv[n, k, 2], qv[n, k, 3] = r[0], r[1], r[2], r[3]
        # Eq. 14 per joint, its change of axes, then the Euler decomposition (rotations.as_euler)
        for j in range(J):
            p, c = jp[j], jc[j]
            w, x, y, z = _qmul(qv[n, p, 0], -qv[n, p, 1], -qv[n, p, 2], -qv[n, p, 3],
                               qv[n, c, 0], qv[n, c, 1], qv[n, c, 2], qv[n, c, 3])
            vx = jB[j, 0, 0] * x + jB[j, 0, 1] * y + jB[j, 0, 2] * z
            vy = jB[j, 1, 0] * x + jB[j, 1, 1] * y + jB[j, 1, 2] * z
            vz = jB[j, 2, 0] * x + jB[j, 2, 1] * y + jB[j, 2, 2] * z
            nn = math.sqrt(w * w + vx * vx + vy * vy + vz * vz)
            if nn > 0.0:
                inv = 1.0 / nn
                w, vx, vy, vz = w * inv, vx * inv, vy * inv, vz * inv
            else:
                w = vx = vy = vz = math.nan
            i_, j_, k_, proper, sign, intrinsic = (eul_axes[j, 0], eul_axes[j, 1], eul_axes[j, 2], eul_axes[j, 3],
                                                   eul_axes[j, 4], eul_axes[j, 5])
            v0 = vx if i_ == 0 else (vy if i_ == 1 else vz)
            v1 = vx if j_ == 0 else (vy if j_ == 1 else vz)
            v2 = vx if k_ == 0 else (vy if k_ == 1 else vz)
            if proper:
                a, b, cc, d = w, v0, v1, v2 * sign
            else:
                a, b, cc, d = w - v1, v0 + v2 * sign, v1 + w, v2 * sign - v0
            theta2 = 2.0 * _atan2(math.sqrt(cc * cc + d * d), math.sqrt(a * a + b * b))
            half_sum = _atan2(b, a)
            half_diff = _atan2(d, cc)
            lock0 = abs(theta2) <= 1e-7
            lockpi = abs(theta2 - math.pi) <= 1e-7
            theta1 = half_sum - half_diff
            theta3 = half_sum + half_diff
            if intrinsic:
                if lock0:
                    theta3 = 2.0 * half_sum
                elif lockpi:
                    theta3 = 2.0 * half_diff
                if lock0 or lockpi:
                    theta1 = 0.0
            else:
                if lock0:
                    theta1 = 2.0 * half_sum
                elif lockpi:
                    theta1 = -2.0 * half_diff
                if lock0 or lockpi:
                    theta3 = 0.0
            if not proper:
                theta3 = theta3 * sign
                theta2 = theta2 - math.pi / 2
            if intrinsic:
                theta1, theta3 = theta3, theta1
            eul[j, 0] = _wrap(theta1)
            eul[j, 1] = _wrap(theta2)
            eul[j, 2] = _wrap(theta3)
        for m in range(dof_j.shape[0]):
            ang[n, m] = eul[dof_j[m], dof_i[m]] * dof_sign[m]
        # Eq. 16: each origin is the sum of the rotated offsets along its path to the root
        for k in range(K):
            s = seg_parent[k]
            r3 = _rotate(qv[n, s, 0], qv[n, s, 1], qv[n, s, 2], qv[n, s, 3], offsets[k, 0], offsets[k, 1], offsets[k, 2])
            gap[k] = not math.isfinite(r3[0])
            rot[k, 0], rot[k, 1], rot[k, 2] = (0.0, 0.0, 0.0) if gap[k] else r3
        for k in range(K):
            ox = oy = oz = 0.0
            bad = False
            for e in range(path_ptr[k], path_ptr[k + 1]):
                m = path_idx[e]
                ox += rot[m, 0]
                oy += rot[m, 1]
                oz += rot[m, 2]
                bad = bad or gap[m]
            origin[k, 0], origin[k, 1], origin[k, 2] = (math.nan, math.nan, math.nan) if bad else (ox, oy, oz)
        for i in range(P):
            s = point_seg[i]
            r3 = _rotate(qv[n, s, 0], qv[n, s, 1], qv[n, s, 2], qv[n, s, 3], point_off[i, 0], point_off[i, 1],
                         point_off[i, 2])
            pos[n, i, 0] = origin[s, 0] + r3[0]
            pos[n, i, 1] = origin[s, 1] + r3[1]
            pos[n, i, 2] = origin[s, 2] + r3[2]


_KERNEL: Callable[..., None] | None = None


def available() -> bool:
    """numba is installed (the compiled kernel can run)."""
    import importlib.util

    return importlib.util.find_spec("numba") is not None


def loaded() -> bool:
    """The compiled kernel is loaded already (numba's import has been paid)."""
    return _KERNEL is not None


def kernel() -> Callable[..., None]:
    """The compiled ``_solve`` (numba ``njit``, cached on disk next to this module)."""
    global _KERNEL
    if _KERNEL is None:
        from numba import njit

        jit = njit(cache=True, nogil=True, error_model="numpy")
        g = globals()
        for name in ("_atan2", "_wrap", "_qmul", "_rotate"):  # the helpers inline into the one kernel
            g[name] = jit(g[name])
        _KERNEL = jit(_solve)
    return _KERNEL


def plumbing(model: Any) -> tuple[np.ndarray, ...]:
    """The model's fixed arrays in the kernel's form (Euler parameters per joint, paths as lists)."""
    from ..rotations.euler import _parse

    J = len(model.joints)
    axes = np.zeros((J, 6), dtype=np.int64)
    for seq, js in model._seq_groups:
        ax, intrinsic = _parse(seq)
        if intrinsic:
            ax = ax[::-1]
        i, j, k = ax
        proper = i == k
        if proper:
            k = 3 - i - j
        sign = (i - j) * (j - k) * (k - i) // 2
        axes[js] = (i, j, k, int(proper), sign, int(intrinsic))
    rows = [np.flatnonzero(model._path[k]) for k in range(model._path.shape[0])]
    ptr = np.cumsum([0] + [len(r) for r in rows]).astype(np.int64)
    idx = np.concatenate(rows).astype(np.int64) if rows else np.zeros(0, np.int64)
    return axes, ptr, idx
