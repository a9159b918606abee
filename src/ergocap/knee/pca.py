"""Principal component analysis and prediction from a part of the features (thesis 5.5).

Rows of the data matrix are subjects (the thesis's ``M`` has them as columns; the
algebra is the same transposed). :func:`fit_pca` is Eq. 3-4: centre, covariance
``M̄ M̄ᵀ / (n - 1)``, eigenvectors by decreasing eigenvalue. With far more features than
subjects (40 000 mesh coordinates, 80 knees) it diagonalises the n × n Gram matrix
instead, which gives the same components in milliseconds.

Predicting the unknown features from the known ones (markers):

* ``"pinv"`` — Eq. 5-6 as printed: the scores solve the known rows of ``x = u + V a`` with
  the pseudo-inverse of the known sub-matrix of ``V`` (least squares), keeping ``k``
  components.
* ``"map"`` — the same system with a prior on the scores (each ``a_i ~ N(0, λ_i)``, the
  eigenvalue) and marker noise ``σ``: the Tikhonov-regularised pseudo-inverse, which is the
  conditional mean of a Gaussian shape model. It tends to ``"pinv"`` with all
  components as ``σ → 0`` where the known rows determine the scores, and stays stable
  where they do not (4 markers, 12 numbers, against 79 components).
* ``"min"`` — Eq. 7: minimise ``Σ_j |f(a) - p_j|`` (Euclidean distance per marker) over
  the scores, non-negative as printed, with scipy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError, InputError

__all__ = ["PCA", "fit_pca", "predict_scores", "PREDICTION_METHODS"]

Array = NDArray[np.float64]

PREDICTION_METHODS = ("map", "pinv", "min")


@dataclass(frozen=True)
class PCA:
    """A fitted PCA.

    Attributes
    ----------
    mean : (D,) the feature means ``u``
    components : (K, D) orthonormal rows, by decreasing variance (``V`` transposed)
    variances : (K,) eigenvalues of the covariance (Eq. 4)
    total_variance : float, the trace of the covariance
    n_samples : int
    """

    mean: Array
    components: Array
    variances: Array
    total_variance: float
    n_samples: int

    @property
    def explained_ratio(self) -> Array:
        """Share of the total variance of each component (Fig. 9)."""
        return self.variances / self.total_variance if self.total_variance > 0 else np.zeros_like(self.variances)

    def n_for_variance(self, share: float) -> int:
        """Fewest components whose cumulative share reaches ``share`` (the thesis uses 0.90)."""
        c = np.cumsum(self.explained_ratio)
        return int(min(len(c), np.searchsorted(c, share - 1e-12) + 1))

    def scores(self, x: ArrayLike) -> Array:
        """``a = V⁻¹ (x - u)`` (Eq. 5); ``V`` is orthonormal so its inverse is its transpose."""
        return (np.asarray(x, float) - self.mean) @ self.components.T

    def reconstruct(self, a: ArrayLike) -> Array:
        """``x = u + Σ a_i b_i`` (Eq. 2, 6) from the first ``len(a)`` scores."""
        a = np.asarray(a, float)
        return self.mean + a @ self.components[: a.shape[-1]]


def fit_pca(X: ArrayLike, n_components: int | None = None, tol: float = 1e-10) -> PCA:
    """PCA of the rows of ``X`` (Eq. 3-4).

    Parameters
    ----------
    X : array_like, shape (n, D)
        One subject a row.
    n_components : int, optional
        Keep at most this many (all with a non-zero eigenvalue by default, ≤ n - 1).
    tol : float
        Eigenvalues below ``tol`` times the largest are dropped (rank deficiency).

    Returns
    -------
    PCA
    """
    X = np.asarray(X, float)
    if X.ndim != 2 or X.shape[0] < 2:
        raise InputError(f"PCA needs at least 2 subjects (rows), got shape {X.shape}")
    n = X.shape[0]
    u = X.mean(0)
    Xc = X - u
    if X.shape[1] > n:
        G = Xc @ Xc.T  # n × n: same non-zero eigenvalues as Xcᵀ Xc
        w, U = np.linalg.eigh(G)
        order = np.argsort(w)[::-1]
        w, U = w[order], U[:, order]
        keep = w > tol * max(w[0], 1e-300)
        w, U = w[keep], U[:, keep]
        comps = (U.T @ Xc) / np.sqrt(w)[:, None]
    else:
        _, s, vt = np.linalg.svd(Xc, full_matrices=False)
        w = s**2
        keep = w > tol * max(w[0] if len(w) else 0.0, 1e-300)
        w, comps = w[keep], vt[keep]
    if n_components is not None:
        w, comps = w[:n_components], comps[:n_components]
    return PCA(u, comps, w / (n - 1), float(np.sum(Xc * Xc) / (n - 1)), n)


def predict_scores(pca: PCA, known: ArrayLike, d: ArrayLike, method: str = "map", n_components: int | None = None,
                   noise_sd: float = 0.0, groups: list[ArrayLike] | None = None, nonnegative: bool = True) -> Array:
    """Scores of a new subject from the known features only.

    Parameters
    ----------
    pca : PCA
    known : array_like of int, shape (m,)
        Feature indices that are measured.
    d : array_like, shape (m,) or (B, m)
        Their measured values (a batch on the first axis for ``map`` and ``pinv``).
    method : {"map", "pinv", "min"}
        See the module.
    n_components : int, optional
        Components used (all by default).
    noise_sd : float
        ``map``: the standard deviation of the measurement of each known feature.
    groups : list of index arrays, optional
        ``min``: which known features form one point (default: consecutive triples).
    nonnegative : bool
        ``min``: keep the scores ≥ 0 as the thesis's Eq. 7 states.

    Returns
    -------
    numpy.ndarray, shape (k,) or (B, k)
    """
    known = np.asarray(known, int)
    k = len(pca.variances) if n_components is None else min(int(n_components), len(pca.variances))
    Vm = pca.components[:k, known].T  # m × k
    r = np.asarray(d, float) - pca.mean[known]
    if method == "pinv":
        return r @ np.linalg.pinv(Vm).T
    if method == "map":
        s2 = max(float(noise_sd), 1e-9 * np.sqrt(pca.variances[0])) ** 2
        A = Vm.T @ Vm + s2 * np.diag(1.0 / pca.variances[:k])
        return np.linalg.solve(A, (r @ Vm).T).T
    if method == "min":
        return _scores_min(Vm, r, groups, nonnegative)
    raise ConfigError(f"prediction method {method!r}: expected one of {', '.join(PREDICTION_METHODS)}")


def _scores_min(Vm: Array, r: Array, groups: list[ArrayLike] | None, nonnegative: bool) -> Array:
    """Eq. 7: ``min_a Σ_j |Vm_j a - r_j|`` with one Euclidean norm per point group."""
    from scipy.optimize import minimize

    if r.ndim != 1:
        raise ConfigError("the 'min' prediction takes one subject at a time")
    m, k = Vm.shape
    g = [np.asarray(x, int) for x in groups] if groups is not None else [np.arange(i, min(i + 3, m)) for i in range(0, m, 3)]
    eps2 = (1e-6 * max(np.abs(r).max(), 1e-12)) ** 2  # smooths |·| at 0 for the gradient

    def f(a: Array) -> tuple[float, Array]:
        e = Vm @ a - r
        val, grad = 0.0, np.zeros(k)
        for idx in g:
            nrm = np.sqrt(e[idx] @ e[idx] + eps2)
            val += nrm
            grad += Vm[idx].T @ (e[idx] / nrm)
        return val, grad

    a0 = np.zeros(k)
    res = minimize(f, a0, jac=True, method="L-BFGS-B", bounds=[(0.0, None)] * k if nonnegative else None)
    return res.x
