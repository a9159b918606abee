"""Least distance between the robot's and the right arm's segments, and its gradient (thesis 4.3).

The robot is the thesis's two segments (joint 2 → joint 4 and joint 4 → joint 6 origins),
the right arm three (shoulder–elbow, elbow–wrist, wrist–hand tip). The least distance
``w`` over the six pairs is the closed-form segment–segment minimum (the clamped
stationary point of the squared distance; Ericson, *Real-Time Collision Detection* 5.1.9,
the same construction as Safeea et al. 2017 cited by the thesis), with its witness points.

Gradient: ``w(q) = min_{t,s} |p_r(q, t) − p_h(s)|``, so by the envelope theorem
``∂w/∂q = J_p(q, t*)ᵀ u`` with ``u`` the unit vector from the human witness point to the
robot one and ``J_p`` the translational Jacobian of the robot witness point held at its
segment fraction ``t*``. The witness point is the affine combination
``(1 − t) o_a + t o_b`` of two joint origins, so ``J_p = (1 − t) J_{o_a} + t J_{o_b}``,
and a joint origin's Jacobian is read off pinocchio's WORLD Jacobian:
column ``i`` of ``J_{o_x}`` is ``v_i + ω_i × o_x`` for the joints up to ``x``, zero after.

The kernels (``*_kernel``) run inside the 1 kHz cycle, compiled by numba (:mod:`._jit`);
the functions without the suffix wrap them for ordinary callers.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from ._jit import jit

__all__ = ["segment_closest_points", "least_distance", "distance_gradient", "least_distance_kernel",
           "gradient_kernel", "HUMAN_SEGMENTS", "HUMAN_POINTS", "LeastDistance", "WITNESS_FIELDS"]

Array = NDArray[np.float64]

#: Right-arm points of the thesis (4.3), in the order the segments chain them.
HUMAN_POINTS = ("right_shoulder", "right_elbow", "right_wrist", "right_hand")
HUMAN_SEGMENTS = ("shoulder-elbow", "elbow-wrist", "wrist-hand")
#: Layout of the kernels' witness record (a float array of 11).
WITNESS_FIELDS = ("distance_m", "robot_segment", "human_segment", "t_robot", "s_human",
                  "robot_x", "robot_y", "robot_z", "human_x", "human_y", "human_z")

_EPS = 1e-12

#: ``(distance_m, robot segment index, human segment index, robot fraction, human fraction,
#: robot point (x, y, z), human point (x, y, z))``
LeastDistance = tuple[float, int, int, float, float, tuple[float, float, float], tuple[float, float, float]]


@jit
def _pair(p1: Array, q1: Array, p2: Array, q2: Array) -> tuple[float, float, float]:
    """Squared distance and the fractions ``(s, t)`` of the closest points of segments p1q1, p2q2."""
    d1x, d1y, d1z = q1[0] - p1[0], q1[1] - p1[1], q1[2] - p1[2]
    d2x, d2y, d2z = q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2]
    rx, ry, rz = p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    if a <= _EPS and e <= _EPS:  # two points
        s = 0.0
        t = 0.0
    elif a <= _EPS:
        s = 0.0
        t = min(max(f / e, 0.0), 1.0)
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e <= _EPS:
            t = 0.0
            s = min(max(-c / a, 0.0), 1.0)
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            den = a * e - b * b
            # Stationary point of |p1 + s d1 − p2 − t d2|²: s clamped, then t, then s again.
            s = min(max((b * f - c * e) / den, 0.0), 1.0) if den > _EPS * a * e else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t = 1.0
                s = min(max((b - c) / a, 0.0), 1.0)
    dx = rx + d1x * s - d2x * t
    dy = ry + d1y * s - d2y * t
    dz = rz + d1z * s - d2z * t
    return dx * dx + dy * dy + dz * dz, s, t


@jit
def least_distance_kernel(R: Array, H: Array, out: Array) -> None:
    """Least distance between chains ``R`` (nr, 3) and ``H`` (nh, 3) into ``out`` (:data:`WITNESS_FIELDS`).

    The first pair of the least distance in robot-major order wins a tie (tied pairs
    share their witness point: a joint common to two segments).
    """
    best = np.inf
    bi, bj, bs, bt = 0, 0, 0.0, 0.0
    for i in range(R.shape[0] - 1):
        for j in range(H.shape[0] - 1):
            d2, s, t = _pair(R[i], R[i + 1], H[j], H[j + 1])
            if d2 < best:
                best, bi, bj, bs, bt = d2, i, j, s, t
    out[0] = np.sqrt(best)
    out[1] = bi
    out[2] = bj
    out[3] = bs
    out[4] = bt
    for k in range(3):
        out[5 + k] = R[bi, k] + bs * (R[bi + 1, k] - R[bi, k])
        out[8 + k] = H[bj, k] + bt * (H[bj + 1, k] - H[bj, k])


@jit
def gradient_kernel(J: Array, oa: Array, ob: Array, support_a: int, support_b: int, t: float, u: Array,
                    out: Array) -> None:
    """``∂w/∂q`` into ``out`` (n,) for the robot witness point ``(1 − t) oa + t ob`` and direction ``u``.

    ``J`` is pinocchio's WORLD Jacobian (6, n); ``support_x`` the number of joints that
    move end point ``x`` (joint ``x``'s own origin: the first ``x``).
    """
    ux, uy, uz = u[0], u[1], u[2]
    # u · (ω × o) = ω · (o × u): one cross product per end point, a dot per column.
    cax, cay, caz = oa[1] * uz - oa[2] * uy, oa[2] * ux - oa[0] * uz, oa[0] * uy - oa[1] * ux
    cbx, cby, cbz = ob[1] * uz - ob[2] * uy, ob[2] * ux - ob[0] * uz, ob[0] * uy - ob[1] * ux
    for i in range(J.shape[1]):
        lin = ux * J[0, i] + uy * J[1, i] + uz * J[2, i]
        acc = 0.0
        if i < support_a:
            acc += (1.0 - t) * (lin + cax * J[3, i] + cay * J[4, i] + caz * J[5, i])
        if i < support_b:
            acc += t * (lin + cbx * J[3, i] + cby * J[4, i] + cbz * J[5, i])
        out[i] = acc


def _chain(points: Sequence[Sequence[float]] | Array, what: str) -> Array:
    a = np.ascontiguousarray(points, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < 2:
        raise ValueError(f"{what}: expected (n >= 2, 3) points, got shape {a.shape}")
    return a


def least_distance(robot_points: Sequence[Sequence[float]] | Array,
                   human_points: Sequence[Sequence[float]] | Array) -> LeastDistance:
    """The least distance between two polylines (robot chain, human arm chain).

    Parameters
    ----------
    robot_points : (nr, 3)
        Chain end points: the robot's joint 2, 4, 6 origins (two segments).
    human_points : (nh, 3)
        The right shoulder, elbow, wrist and hand tip (three segments), same frame.

    Returns
    -------
    LeastDistance
    """
    out = np.empty(11)
    least_distance_kernel(_chain(robot_points, "robot points"), _chain(human_points, "human points"), out)
    o = out.tolist()
    return o[0], int(o[1]), int(o[2]), o[3], o[4], (o[5], o[6], o[7]), (o[8], o[9], o[10])


def segment_closest_points(p1: Sequence[float], q1: Sequence[float], p2: Sequence[float], q2: Sequence[float]
                           ) -> tuple[float, float, float, tuple[float, float, float], tuple[float, float, float]]:
    """Closest points of segments ``p1 q1`` and ``p2 q2``.

    Returns
    -------
    distance : float
    s, t : float
        Fractions along the first and the second segment, in [0, 1].
    c1, c2 : tuple of 3 floats
        The witness points ``p1 + s (q1 − p1)`` and ``p2 + t (q2 − p2)``.

    Notes
    -----
    Parallel segments have a line of closest pairs; the one at ``s = 0`` (clamped) is
    returned. Degenerate (zero-length) segments are points.
    """
    d, _, _, s, t, c1, c2 = least_distance((p1, q1), (p2, q2))
    return d, s, t, c1, c2


def distance_gradient(J_world: Array, o_a: Sequence[float], o_b: Sequence[float], support_a: int, support_b: int,
                      t: float, u: Sequence[float]) -> Array:
    """``∂w/∂q`` (n,) for the robot witness point ``(1 − t) o_a + t o_b`` and unit direction ``u``.

    Parameters
    ----------
    J_world : numpy.ndarray, shape (6, n)
        Pinocchio's WORLD Jacobian (``data.J`` after ``computeJointJacobians``).
    o_a, o_b : (x, y, z)
        The segment's end points: joint origins.
    support_a, support_b : int
        Number of joints moving each end point.
    t : float
    u : (x, y, z)
        Unit vector from the human witness point to the robot one.
    """
    out = np.empty(J_world.shape[1])
    gradient_kernel(np.asarray(J_world, dtype=float), np.asarray(o_a, dtype=float), np.asarray(o_b, dtype=float),
                    int(support_a), int(support_b), float(t), np.asarray(u, dtype=float), out)
    return out
