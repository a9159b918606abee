"""The motion kernel compiled with numba: :func:`ergocap.kinematics.solve` in one loop over the frames.

Same equations as the array form in ``motion.py`` (Eq. 2, 14, 15, 16), which stays the
reference: ``tests/test_kinematics_compiled.py`` holds the two to 1e-12 (they differ by
rounding only, ~2e-15). Why a compiled loop: a 17-IMU frame is ~3 kflop and 48
two-argument arc tangents; as numpy array passes each flop is a pass over memory and
``np.arctan2``/``np.hypot`` cost 23-26 ns per element (glibc, not vectorised) — 2 µs per
frame in the arc tangents alone, a ceiling of ~500 k frames per CPU second. Here the
arc tangent is Cephes' ``atan`` (rational approximation after range reduction, relative
error ≤ 2e-16) with ``atan2``'s quadrant and signed-zero rules, written without branches.

Layout (what makes it ~1 µs → ~0.6 µs per 17-IMU frame on one core): frames are taken in
blocks of 16; the segment orientations of a block are kept component by component
(``S[segment, component, frame]``), so each joint's decomposition is one branch-free loop
over the block's frames that the compiler turns into SIMD code (4 frames per AVX2
instruction); the decomposition skips normalising the joint quaternion, as every angle
is an ``atan2`` of two of its components (scale-free) — a zero quaternion still gives
NaN, as in the array form; and multiply-adds are fused (``fastmath={"contract"}``: an
ulp of rounding, no change to NaN or signed-zero rules, unlike full fastmath).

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
    th = th + 2 * math.pi if th <= -math.pi else th
    return th - 2 * math.pi if th > math.pi else th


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
    BL = 16  # frames per block (8-64 measured the same)
    S = np.empty((K, 4, BL))  # the block's q_VCS_BCS, component-major: contiguous over frames
    E = np.empty((J, 3, BL))
    rot = np.empty((K, 3))
    gap = np.empty(K, np.bool_)
    origin = np.empty((K, 3))
    aw, ax, ay, az = A[0], A[1], A[2], A[3]
    for n0 in range(0, N, BL):
        nb = min(BL, N - n0)
        for b in range(nb):
            n = n0 + b
            for k in range(K):
                t = _qmul(aw, ax, ay, az, q[n, k, 0], q[n, k, 1], q[n, k, 2], q[n, k, 3])
                r = _qmul(t[0], t[1], t[2], t[3], B[k, 0], B[k, 1], B[k, 2], B[k, 3])
                qv[n, k, 0], qv[n, k, 1], qv[n, k, 2], qv[n, k, 3] = r[0], r[1], r[2], r[3]
                S[k, 0, b], S[k, 1, b], S[k, 2, b], S[k, 3, b] = r[0], r[1], r[2], r[3]
        for j in range(J):
            p, c = jp[j], jc[j]
            i_, j_, k_, proper, sign, intrinsic = (eul_axes[j, 0], eul_axes[j, 1], eul_axes[j, 2], eul_axes[j, 3],
                                                   eul_axes[j, 4], eul_axes[j, 5])
            m00, m01, m02 = jB[j, 0, 0], jB[j, 0, 1], jB[j, 0, 2]
            m10, m11, m12 = jB[j, 1, 0], jB[j, 1, 1], jB[j, 1, 2]
            m20, m21, m22 = jB[j, 2, 0], jB[j, 2, 1], jB[j, 2, 2]
            Sp, Sc, Ej = S[p], S[c], E[j]
            for b in range(nb):  # branch-free over the frames of the block: vectorised
                w, x, y, z = _qmul(Sp[0, b], -Sp[1, b], -Sp[2, b], -Sp[3, b], Sc[0, b], Sc[1, b], Sc[2, b], Sc[3, b])
                vx = m00 * x + m01 * y + m02 * z
                vy = m10 * x + m11 * y + m12 * z
                vz = m20 * x + m21 * y + m22 * z
                # Not normalised: every angle below is an atan2 of two components (scale-free);
                # a zero (or NaN) quaternion gives NaN angles, as the array form's normalisation.
                zero = not (w * w + vx * vx + vy * vy + vz * vz > 0.0)
                w = math.nan if zero else w
                vx = math.nan if zero else vx
                vy = math.nan if zero else vy
                vz = math.nan if zero else vz
                v0 = vx if i_ == 0 else (vy if i_ == 1 else vz)
                v1 = vx if j_ == 0 else (vy if j_ == 1 else vz)
                v2 = vx if k_ == 0 else (vy if k_ == 1 else vz)
                a = w if proper else w - v1
                bb = v0 if proper else v0 + v2 * sign
                cc = v1 if proper else v1 + w
                d = v2 * sign if proper else v2 * sign - v0
                theta2 = 2.0 * _atan2(math.sqrt(cc * cc + d * d), math.sqrt(a * a + bb * bb))
                half_sum = _atan2(bb, a)
                half_diff = _atan2(d, cc)
                lock0 = abs(theta2) <= 1e-7
                lockpi = abs(theta2 - math.pi) <= 1e-7
                lock = lock0 or lockpi
                theta1 = half_sum - half_diff
                theta3 = half_sum + half_diff
                if intrinsic:
                    theta3 = 2.0 * half_sum if lock0 else (2.0 * half_diff if lockpi else theta3)
                    theta1 = 0.0 if lock else theta1
                else:
                    theta1 = 2.0 * half_sum if lock0 else (-2.0 * half_diff if lockpi else theta1)
                    theta3 = 0.0 if lock else theta3
                if not proper:
                    theta3 = theta3 * sign
                    theta2 = theta2 - math.pi / 2
                t1 = theta3 if intrinsic else theta1
                t3 = theta1 if intrinsic else theta3
                Ej[0, b] = _wrap(t1)
                Ej[1, b] = _wrap(theta2)
                Ej[2, b] = _wrap(t3)
        for b in range(nb):
            n = n0 + b
            for m in range(dof_j.shape[0]):
                ang[n, m] = E[dof_j[m], dof_i[m], b] * dof_sign[m]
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


def preload() -> bool:
    """Load the kernel now, when numba is installed, so that every later ``solve`` runs it
    whatever the block's size: for a long-lived process (a fleet worker assessing shift after
    shift, the live service) numba's import is paid once, not weighed per call. True when
    loaded."""
    if not available():
        return False
    kernel()
    return True


def kernel() -> Callable[..., None]:
    """The compiled ``_solve`` (numba ``njit``, cached on disk next to this module)."""
    global _KERNEL
    if _KERNEL is None:
        from numba import njit

        # contract: fused multiply-adds (rounding differs by an ulp, not NaN or signed-zero rules)
        jit = njit(cache=True, nogil=True, error_model="numpy", fastmath={"contract"})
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
