"""Averages on the rotation group and on the axis sphere.

* :func:`markley_mean` — the weighted quaternion average of Markley et al. (2007,
  J. Guid. Control Dyn. 30(4)), thesis ch. 2 ref. [35]: the eigenvector of the largest
  eigenvalue of ``M = Σ wᵢ qᵢ qᵢᵀ``. It is sign-invariant (``q`` and ``-q`` count the
  same), which a plain arithmetic mean is not.
* :func:`axis_mean` — the same idea for undirected axes (thesis Eq. 12-13): samples of
  a joint axis flip sign with the direction of motion, so their arithmetic mean can be
  zero while the leading eigenvector of ``Σ vᵢ vᵢᵀ`` is the axis.
* :func:`rotation_axes` — the unit rotation axis between consecutive orientations
  (thesis Eq. 11).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .quaternion import angle, as_rotvec, canonical, conjugate, multiply, normalize

__all__ = ["markley_mean", "axis_mean", "AxisMean", "rotation_axes", "spread_rad"]


def markley_mean(q: ArrayLike, weights: ArrayLike | None = None) -> NDArray[np.float64]:
    """Weighted average of unit quaternions (Markley 2007).

    Parameters
    ----------
    q : array_like, shape (N, 4) or (N, S, 4)
        Quaternions to average over the first axis. Rows containing NaN are ignored.
    weights : array_like, shape (N,), optional
        Non-negative weights; uniform by default.

    Returns
    -------
    numpy.ndarray, shape (4,) or (S, 4)
        The average, with ``w >= 0``.

    Raises
    ------
    ValueError
        If no finite quaternion is left to average.
    """
    q = normalize(q)
    n = q.shape[0]
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (n,):
        raise ValueError(f"weights must have shape ({n},), got {w.shape}")
    if np.any(w < 0):
        raise ValueError("weights must be non-negative")
    finite = np.all(np.isfinite(q), axis=-1)  # (N,) or (N, S)
    wq = np.where(finite[..., None], q, 0.0)
    wf = w.reshape((n,) + (1,) * (q.ndim - 1)) * finite[..., None]
    if np.any(np.sum(wf[..., 0], axis=0) <= 0):
        raise ValueError("no finite quaternion with positive weight to average")
    M = np.einsum("n...i,n...j->...ij", wf * wq, wq)
    _, vecs = np.linalg.eigh(M)
    return canonical(vecs[..., :, -1])


@dataclass(frozen=True)
class AxisMean:
    """Result of :func:`axis_mean`.

    Attributes
    ----------
    axis : numpy.ndarray, shape (3,)
        Unit axis (sign arbitrary unless a reference was given).
    eigenvalues : numpy.ndarray, shape (3,)
        Eigenvalues of the normalised scatter matrix, descending, summing to 1.
    planarity : float
        ``λ1 / (λ1 + λ2 + λ3)``: 1 when every sample lies on one axis (a clean
        single-axis movement), 1/3 for directions spread uniformly.
    n_samples : int
        Samples that entered the average.
    """

    axis: NDArray[np.float64]
    eigenvalues: NDArray[np.float64]
    planarity: float
    n_samples: int


def axis_mean(
    v: ArrayLike, weights: ArrayLike | None = None, reference: ArrayLike | None = None
) -> AxisMean:
    """Average undirected axes as the leading eigenvector of ``Σ wᵢ vᵢ vᵢᵀ`` (thesis Eq. 12-13).

    Parameters
    ----------
    v : array_like, shape (N, 3)
        Axis samples; they are normalised, rows with NaN or zero norm are ignored.
    weights : array_like, shape (N,), optional
        Non-negative weights (for example the rotation speed of each sample).
    reference : array_like, shape (3,), optional
        If given, the sign of the result is chosen so that it points within 90° of it.

    Returns
    -------
    AxisMean
    """
    v = np.asarray(v, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"axis samples need shape (N, 3), got {v.shape}")
    n = np.linalg.norm(v, axis=1)
    ok = np.isfinite(n) & (n > 0)
    w = np.ones(len(v)) if weights is None else np.asarray(weights, dtype=float)
    ok &= np.isfinite(w) & (w > 0)
    if not np.any(ok):
        raise ValueError("no valid axis sample to average")
    u = v[ok] / n[ok, None]
    M = np.einsum("n,ni,nj->ij", w[ok], u, u)
    vals, vecs = np.linalg.eigh(M)
    vals = vals[::-1] / np.sum(vals)
    axis = vecs[:, -1]
    if reference is not None and np.dot(axis, np.asarray(reference, dtype=float)) < 0:
        axis = -axis
    return AxisMean(axis=axis, eigenvalues=vals, planarity=float(vals[0]), n_samples=int(ok.sum()))


def rotation_axes(q: ArrayLike, min_angle_rad: float = 0.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Unit rotation axes between consecutive orientations (thesis Eq. 11).

    For ``q = q_E_B(t)`` the axis of ``q(t)* ⊗ q(t+1)`` is the direction of the angular
    velocity expressed in the moving frame B.

    Parameters
    ----------
    q : array_like, shape (N, 4)
        Orientation series.
    min_angle_rad : float
        Steps that rotate less than this are returned as NaN (too noisy to give a
        direction).

    Returns
    -------
    axes : numpy.ndarray, shape (N-1, 3)
        Unit axes in frame B (NaN for rejected steps).
    step_angle_rad : numpy.ndarray, shape (N-1,)
        Rotation angle of each step.
    """
    q = normalize(q)
    dq = multiply(conjugate(q[:-1]), q[1:])
    rv = as_rotvec(dq)
    ang = np.linalg.norm(rv, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        axes = rv / ang[:, None]
    axes[~(ang > min_angle_rad)] = np.nan
    return axes, ang


def spread_rad(q: ArrayLike, mean: ArrayLike | None = None) -> float:
    """RMS angle in radians between quaternions and their (Markley) mean.

    Parameters
    ----------
    q : array_like, shape (N, 4)
    mean : array_like, shape (4,), optional
        Precomputed mean.

    Returns
    -------
    float
    """
    q = normalize(q)
    q = q[np.all(np.isfinite(q), axis=-1)]
    m = markley_mean(q) if mean is None else np.asarray(mean, dtype=float)
    return float(np.sqrt(np.mean(angle(multiply(conjugate(m), q)) ** 2)))
