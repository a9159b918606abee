"""Rigid registration of corresponding points (Kabsch) and generalised Procrustes alignment.

The PCA model works in the frame of its markers: every training knee is moved so that
its markers best match (least squares, rotation and translation only, no scaling) one
reference configuration, the mean of the aligned markers (generalised Procrustes). A
new subject's markers are moved the same way, the knee is predicted there and moved
back: the prediction is in whatever frame the markers were given in.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["kabsch", "apply_rigid", "invert_rigid", "generalised_procrustes"]

Array = NDArray[np.float64]


def kabsch(A: ArrayLike, B: ArrayLike) -> tuple[Array, Array]:
    """Rotation ``R`` and translation ``t`` with ``R a + t ≈ b`` in least squares.

    Parameters
    ----------
    A : array_like, shape (P, 3) or (N, P, 3)
        Points to move (a batch of N point sets allowed).
    B : array_like, shape (P, 3) or (N, P, 3)
        Their targets.

    Returns
    -------
    R : (3, 3) or (N, 3, 3), proper rotations
    t : (3,) or (N, 3)
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    single = A.ndim == 2
    A3 = A[None] if single else A
    B3 = np.broadcast_to(B, A3.shape) if B.ndim == 2 else B
    ca, cb = A3.mean(1), B3.mean(1)
    H = np.matmul(np.swapaxes(A3 - ca[:, None], 1, 2), B3 - cb[:, None])  # (N, 3, 3)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("nji,nkj->nik", Vt, U)))  # det(V Uᵀ)
    D = np.zeros((len(A3), 3, 3))
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    D[:, 2, 2] = np.where(d == 0, 1.0, d)
    R = np.einsum("nji,njk,nlk->nil", Vt, D, U)  # V D Uᵀ
    t = cb - np.einsum("nij,nj->ni", R, ca)
    return (R[0], t[0]) if single else (R, t)


def apply_rigid(R: ArrayLike, t: ArrayLike, p: ArrayLike) -> Array:
    """``R p + t`` for points ``p`` (..., P, 3); batched ``R`` (N, 3, 3) with ``p`` (N, P, 3)."""
    R = np.asarray(R, float)
    p = np.asarray(p, float)
    t = np.asarray(t, float)
    if R.ndim == 3:
        return np.matmul(p, np.swapaxes(R, 1, 2)) + t[:, None]
    return p @ R.T + t


def invert_rigid(R: ArrayLike, t: ArrayLike) -> tuple[Array, Array]:
    """The inverse motion: ``p = Rᵀ (q - t)``."""
    R = np.asarray(R, float)
    Rt = np.swapaxes(R, -1, -2)
    return Rt, -np.einsum("...ij,...j->...i", Rt, np.asarray(t, float))


def generalised_procrustes(points: ArrayLike, iterations: int = 10, tol: float = 1e-12) -> tuple[Array, Array, Array]:
    """Align N point sets to their common mean (rigid, no scaling).

    Parameters
    ----------
    points : array_like, shape (N, P, 3)
    iterations : int
    tol : float
        Stop when the reference moves less than this (RMS, the points' unit).

    Returns
    -------
    reference : (P, 3) the mean of the aligned sets
    R : (N, 3, 3)
    t : (N, 3)
        ``apply_rigid(R, t, points)`` are the aligned sets.
    """
    X = np.asarray(points, float)
    ref = X.mean(0)
    for _ in range(max(1, iterations)):
        R, t = kabsch(X, ref)
        new = apply_rigid(R, t, X).mean(0)
        # Pin the reference to where the raw mean was, so the frame does not drift.
        Rr, tr = kabsch(new, X.mean(0))
        new = apply_rigid(Rr, tr, new)
        done = np.sqrt(np.mean(np.sum((new - ref) ** 2, -1))) < tol
        ref = new
        if done:
            break
    R, t = kabsch(X, ref)
    return ref, R, t
