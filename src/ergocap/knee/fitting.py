"""Least-squares fits of the primitives the knee frames are built from: line, plane, sphere.

* :func:`fit_line` — the best-fit line through points by SVD (thesis 5.1: the long axis
  through the slice centroids).
* :func:`fit_plane` — the total-least-squares plane (tibial plateau, Eq. 8 features).
* :func:`fit_sphere` — the algebraic (Kåsa) sphere, refined by geometric least squares
  with scipy (condyle spheres, femoral head). The algebraic fit minimises an algebraic,
  not a geometric, residual, which on a small noisy cap (a condyle) is not the same.

Everything is in the units of the input (metres inside ergocap).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = ["Line", "Plane", "Sphere", "fit_line", "fit_plane", "fit_sphere"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Line:
    """A line ``point + s * direction``; ``rms`` is the RMS distance of the fitted points."""

    point: Array
    direction: Array
    rms: float


@dataclass(frozen=True)
class Plane:
    """A plane through ``point`` with unit ``normal``; ``rms`` as for :class:`Line`."""

    point: Array
    normal: Array
    rms: float


@dataclass(frozen=True)
class Sphere:
    """A sphere; ``rms`` is the RMS of ``|p - centre| - radius`` over the fitted points."""

    centre: Array
    radius: float
    rms: float


def _points(points: ArrayLike, least: int, what: str) -> Array:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"{what}: expected points of shape (N, 3), got {p.shape}")
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) < least:
        raise InputError(f"{what}: needs at least {least} finite points, got {len(p)}")
    return p


def _weights(weights: ArrayLike | None, n: int) -> Array:
    if weights is None:
        return np.full(n, 1.0 / n)
    w = np.asarray(weights, dtype=float)
    if w.shape != (n,) or np.any(w < 0) or w.sum() <= 0:
        raise InputError(f"weights must be {n} non-negative numbers with a positive sum")
    return w / w.sum()


def _centred_svd(points: ArrayLike, weights: ArrayLike | None, least: int, what: str):
    """Points, weights, weighted centroid and the SVD of the weighted, centred points."""
    p = _points(points, least, what)
    w = _weights(weights, len(p))
    c = w @ p
    _, s, vt = np.linalg.svd((p - c) * np.sqrt(w)[:, None], full_matrices=False)
    return p, w, c, s, vt


def fit_line(points: ArrayLike, weights: ArrayLike | None = None) -> Line:
    """Best-fit line through points (principal direction of the centred points).

    Parameters
    ----------
    points : array_like, shape (N, 3)
    weights : array_like, shape (N,), optional

    Returns
    -------
    Line
        ``direction`` is a unit vector with an arbitrary sign (callers orient it).
    """
    p, w, c, _, vt = _centred_svd(points, weights, 2, "line fit")
    d = vt[0]
    r = (p - c) - np.outer((p - c) @ d, d)
    return Line(c, d, float(np.sqrt(w @ np.sum(r * r, axis=1))))


def fit_plane(points: ArrayLike, weights: ArrayLike | None = None) -> Plane:
    """Total-least-squares plane: through the (weighted) centroid, normal = least-variance direction.

    Parameters
    ----------
    points : array_like, shape (N, 3)
    weights : array_like, shape (N,), optional

    Returns
    -------
    Plane
        ``normal`` has an arbitrary sign (callers orient it).
    """
    p, w, c, s, vt = _centred_svd(points, weights, 3, "plane fit")
    if s[1] <= 1e-12 * max(s[0], 1e-300):
        raise InputError("plane fit: the points are collinear")
    n = vt[2]
    return Plane(c, n, float(np.sqrt(w @ ((p - c) @ n) ** 2)))


def fit_sphere(points: ArrayLike, weights: ArrayLike | None = None) -> Sphere:
    """Sphere through points: algebraic first guess, then geometric least squares.

    Parameters
    ----------
    points : array_like, shape (N, 3)
        At least 4 points not on one plane.
    weights : array_like, shape (N,), optional

    Returns
    -------
    Sphere

    Raises
    ------
    InputError
        Fewer than 4 points, or points on a plane or a line (no unique sphere).
    """
    from scipy.optimize import least_squares

    p = _points(points, 4, "sphere fit")
    w = _weights(weights, len(p))
    c0 = w @ p
    q = p - c0  # centred: the algebraic system is better conditioned
    # |q|^2 = 2 q.c + k  with k = r^2 - |c|^2 (Kåsa): linear in (c, k).
    A = np.column_stack([2 * q, np.ones(len(q))]) * np.sqrt(w)[:, None]
    b = np.sum(q * q, axis=1) * np.sqrt(w)
    sol, _, rank, sv = np.linalg.lstsq(A, b, rcond=None)
    if rank < 4 or sv[-1] <= 1e-9 * sv[0]:
        raise InputError("sphere fit: the points lie on a plane or a line (no unique sphere)")
    c, k = sol[:3], sol[3]
    r0 = float(np.sqrt(max(k + c @ c, 1e-30)))
    sw = np.sqrt(w)

    def resid(x: Array) -> Array:
        return sw * (np.linalg.norm(q - x[:3], axis=1) - x[3])

    res = least_squares(resid, np.r_[c, r0], method="lm", x_scale="jac")
    c, r = res.x[:3], float(abs(res.x[3]))
    rms = float(np.sqrt(w @ (np.linalg.norm(q - c, axis=1) - r) ** 2))
    return Sphere(c + c0, r, rms)
