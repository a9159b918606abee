"""The magnetometer as heading evidence: a constant field in each sensor's own earth frame.

Model, per sensor and recording: the fusion earth frame ECS of the sensor does not move,
the magnetic field ``M`` is constant in it, and the magnetometer reads it through a
constant sensor-fixed (hard-iron) offset ``b``::

    R_ECS_TRF(t) · (m(t) − b) = M + noise

``R_ECS_TRF`` is the fusion's own orientation, so the model needs no heading: it holds
whatever each fusion's heading is. Two sensors in one homogeneous field see the same
field, each in its own ECS, so the heading of ``M`` in each ECS tells how the two ECS
are turned against each other about the vertical — the correction this stage applies.

The model is linear in ``θ = (b, M)``: each sample adds ``J = [R, I]`` (3×6) to normal
equations. ``b`` is observable only when the sensor turns (for a still sensor ``R b``
and ``M`` cannot be told apart), so it carries a prior: the offset found in the
calibration session (:mod:`ergocap.heading.prior`) or zero.

On the bundled Movella DOT data the upper-arm DOT's magnetometer carries an offset of
0.18 of the field strength (docs/validation.md); left in, it turns that sensor's
magnetic heading by 15-25°, the error that made VQF 9D re-fusion unusable there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["FieldState", "normal_equations", "normal_equations_many", "solve_field", "field_residual", "heading_rad", "dip_rad", "heading_sd_rad"]

Array = NDArray[np.float64]


def normal_equations(R: Array, m: Array, w: Array) -> tuple[Array, Array, float, float]:
    """Normal-equation increments of the field model over a set of samples.

    Parameters
    ----------
    R : numpy.ndarray, shape (n, 3, 3)
        ``R_ECS_TRF`` per sample.
    m : numpy.ndarray, shape (n, 3)
        Magnetometer readings (TRF).
    w : numpy.ndarray, shape (n,)
        Sample weights (0 or 1: the gate).

    Returns
    -------
    N : numpy.ndarray, shape (6, 6)
    g : numpy.ndarray, shape (6,)
    count : float
        Sum of the weights.
    yy : float
        Weighted sum of ``|R m|²`` (for the residual variance).
    """
    N, g, W, yy = normal_equations_many(R[:, None], m[:, None], w[:, None])
    return N[0], g[0], float(W[0]), float(yy[0])


def normal_equations_many(R: Array, m: Array, w: Array) -> tuple[Array, Array, Array, Array]:
    """:func:`normal_equations` of every sensor at once (the online estimator's epoch).

    Parameters
    ----------
    R : numpy.ndarray, shape (n, S, 3, 3)
    m : numpy.ndarray, shape (n, S, 3)
    w : numpy.ndarray, shape (n, S)

    Returns
    -------
    N : (S, 6, 6), g : (S, 6), count : (S,), yy : (S,)
        Sensor ``j``'s entries are :func:`normal_equations` of its column (a sensor with no
        weight gets zeros); :func:`normal_equations` is this for one sensor.
    """
    S = w.shape[1]
    W = w.sum(axis=0)
    y = np.einsum("nsij,nsj->nsi", R, m)
    St = np.einsum("ns,nsji->sij", w, R)
    N = np.zeros((S, 6, 6))
    eye = np.eye(3)
    N[:, :3, :3] = W[:, None, None] * eye
    N[:, :3, 3:] = St
    N[:, 3:, :3] = St.transpose(0, 2, 1)
    N[:, 3:, 3:] = W[:, None, None] * eye
    g = np.concatenate([np.einsum("ns,nsi->si", w, m), np.einsum("ns,nsi->si", w, y)], axis=1)
    return N, g, W, np.einsum("ns,nsi,nsi->s", w, y, y)


def solve_field(N: Array, g: Array, prior_info: Array, prior_b: Array, estimate_b: bool) -> tuple[Array, Array]:
    """Hard-iron offset ``b`` and field ``M`` from accumulated normal equations and the prior.

    With ``estimate_b`` false, ``b`` is the prior's and only ``M`` is solved.
    """
    if not estimate_b:
        n = N[3, 3]
        M = (g[3:] - N[3:, :3] @ prior_b) / n
        return prior_b.copy(), M
    A = N.copy()
    r = g.copy()
    A[:3, :3] += prior_info
    r[:3] += prior_info @ prior_b
    th = np.linalg.solve(A, r)
    return th[:3], th[3:]


def field_residual(R: Array, m: Array, b: Array, M: Array) -> Array:
    """``|R (m − b) − M|`` per sample."""
    return np.linalg.norm(np.einsum("nij,nj->ni", R, m - b) - M, axis=-1)


def heading_rad(M: Array) -> float:
    """Heading (about the ECS z axis, from x towards y) of the field's horizontal part."""
    return float(np.arctan2(M[1], M[0]))


def dip_rad(M: Array) -> float:
    """Angle of the field below the horizontal (ECS z up)."""
    return float(np.arctan2(-M[2], np.hypot(M[0], M[1])))


def heading_sd_rad(N: Array, prior_info: Array, M: Array, noise_sd: float, estimate_b: bool) -> float:
    """Standard deviation of :func:`heading_rad` of ``M`` from the normal equations.

    The covariance of ``M`` (the lower-right block of the inverse normal matrix, scaled
    by the per-component noise variance) projected on the horizontal direction
    perpendicular to ``M``, over the horizontal field strength.
    """
    h = np.hypot(M[0], M[1])
    if h <= 0 or N[3, 3] <= 0:
        return float("inf")
    if estimate_b:
        A = N.copy()
        A[:3, :3] += prior_info
        try:
            C = np.linalg.inv(A)[3:, 3:]
        except np.linalg.LinAlgError:
            return float("inf")
        # The prior's uncertainty of b enters M through the coupling block.
    else:
        C = np.eye(3) / N[3, 3]
    u = np.array([-M[1], M[0], 0.0]) / h  # horizontal, perpendicular to M
    return float(np.sqrt(max(u @ C @ u, 0.0)) * noise_sd / h)


@dataclass
class FieldState:
    """Accumulated evidence of one sensor's field model (online estimator state).

    Attributes
    ----------
    N, g : numpy.ndarray
        Normal equations of the accepted data (decayed with the memory time constant).
    count : float
        Effective number of accepted samples.
    yy : float
        Weighted sum of ``|R m|²`` (residual variance bookkeeping).
    b, M : numpy.ndarray or None
        Current estimate; ``None`` before the first accepted sample.
    rejected_run : int
        Consecutive samples rejected by the gate (for re-acquisition).
    accepted_total, seen_total : int
        Counters for the report.
    """

    N: Array
    g: Array
    count: float = 0.0
    yy: float = 0.0
    b: Array | None = None
    M: Array | None = None
    rejected_run: int = 0
    accepted_total: int = 0
    seen_total: int = 0

    @classmethod
    def empty(cls) -> "FieldState":
        return cls(np.zeros((6, 6)), np.zeros(6))

    def reset_data(self) -> None:
        """Forget the data (keep counters): the field it locked onto was not the real one."""
        self.N = np.zeros((6, 6))
        self.g = np.zeros(6)
        self.count = 0.0
        self.yy = 0.0
        self.M = None
