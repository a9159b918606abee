"""The null-space collision-avoidance law (thesis 4.3, Eq. 3-4), with the misprint fixed.

Eq. 3 as printed, ``τ = k (I − Jᵀ J†) ∂w/∂q``, is not a null-space projector (``Jᵀ J†``
is 7×6 · 6×7 only with ``J†`` transposed): the law is Khatib's / Ficuciello's

    τ_null = k (I − Jᵀ (J⁺)ᵀ) ∂w/∂q,        k = h / (1 + e^{s (w − w_mid)})      (Eq. 4)

with ``J⁺`` the Moore-Penrose inverse of the 6×7 end-effector Jacobian. Then
``(J⁺)ᵀ τ_null = 0``: no static wrench at the end effector.

Fast form (the 1 kHz cycle): ``J`` has full row rank away from singularities, so
``J⁺ = Jᵀ (J Jᵀ)⁻¹`` and ``Jᵀ (J⁺)ᵀ g = Jᵀ (J Jᵀ)⁻¹ J g``: one 6×6 Cholesky solve
(LAPACK ``dposv``) instead of an SVD. This is the orthogonal projector onto the row
space of ``J``, which is the same for any Jacobian ``A J`` with ``A`` invertible (another
reference point or frame of the same end effector), so pinocchio's WORLD Jacobian of the
whole chain serves as well as the TCP one. Near a singularity (Cholesky pivot ratio
below ``min_pivot_ratio``) it falls back to ``numpy.linalg.pinv``.

Faster still, and what the cycle uses (:class:`NullSpaceProjector`): a 6×7 Jacobian of
rank 6 has a one-dimensional null space, so the projector is ``n nᵀ / nᵀn`` for any null
vector ``n``. It comes from one 7×7 LAPACK solve ``[J; cᵀ] n = e₇`` with ``c`` the previous
cycle's null vector (nonsingular while ``n·c ≠ 0``, which continuity of the motion
guarantees between 1 ms cycles); an SVD re-seeds ``c`` when that fails.

Dynamically consistent projector (optional): ``τ = (I − Jᵀ J̄ᵀ) g`` with
``J̄ = M⁻¹ Jᵀ (J M⁻¹ Jᵀ)⁻¹`` gives ``J M⁻¹ τ = 0``: no end-effector *acceleration* from
``τ``, whereas the kinematic projector gives no static *wrench*.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ._jit import jit

__all__ = ["NullSpaceParams", "sigmoid_gain", "project_pinv", "project_kinematic", "project_dynamic", "PROJECTORS",
           "NullSpaceProjector", "null_vector_kernel"]

Array = NDArray[np.float64]
#: ``"none"`` applies the raw gradient ``k ∂w/∂q`` (a control experiment: what the projector prevents).
PROJECTORS = ("kinematic", "dynamic", "none")


@dataclass(frozen=True)
class NullSpaceParams:
    """Gains of Eq. 4 and the projector choice.

    Attributes
    ----------
    h : float
        Gain constant (N; the torque scale per metre of lever, thesis: 3).
    s : float
        Sigmoid steepness (1/m, thesis: 30).
    w_mid : float
        Distance at which the gain is ``h / 2`` (m, thesis: 0.6).
    projector : str
        ``"kinematic"`` (Eq. 3), ``"dynamic"`` (dynamically consistent) or ``"none"``
        (unprojected gradient; for comparison only).
    """

    h: float = 3.0
    s: float = 30.0
    w_mid: float = 0.6
    projector: str = "kinematic"

    def __post_init__(self) -> None:
        for name in ("h", "s", "w_mid"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ConfigError(f"null-space params: {name} = {v!r}: expected a finite number")
        if self.h < 0 or self.s <= 0 or self.w_mid < 0:
            raise ConfigError(f"null-space params: expected h >= 0, s > 0, w_mid >= 0; got h={self.h}, s={self.s}, "
                              f"w_mid={self.w_mid}")
        if self.projector not in PROJECTORS:
            raise ConfigError(f"null-space params: projector = {self.projector!r}: expected one of {PROJECTORS}")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None, where: str = "params") -> "NullSpaceParams":
        """From ``{"h": …, "s": …, "w_mid": …, "projector": …}`` (missing keys: defaults)."""
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise ConfigError(f"{where}: expected an object with h, s, w_mid, got {type(data).__name__}")
        unknown = set(data) - {"h", "s", "w_mid", "projector"}
        if unknown:
            raise ConfigError(f"{where}: unknown keys {sorted(unknown)}; expected h, s, w_mid, projector")
        kw: dict[str, Any] = {}
        for k in ("h", "s", "w_mid"):
            if k in data:
                v = data[k]
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise ConfigError(f"{where}.{k} = {v!r}: expected a number")
                kw[k] = float(v)
        if "projector" in data:
            kw["projector"] = str(data["projector"])
        try:
            return cls(**kw)
        except ConfigError as e:
            raise ConfigError(f"{where}: {e}") from None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@jit
def sigmoid_gain(w: float, h: float, s: float, w_mid: float) -> float:
    """``k = h / (1 + e^{s (w − w_mid)})`` (Eq. 4), without overflow far away."""
    x = s * (w - w_mid)
    if x > 700.0:  # e^x overflows a double; k is 0 to machine precision long before
        return 0.0
    return h / (1.0 + math.exp(x))


def project_pinv(J: Array, g: Array) -> Array:
    """``(I − Jᵀ (J⁺)ᵀ) g`` with numpy's SVD pseudo-inverse: the plain way (reference)."""
    return g - J.T @ (np.linalg.pinv(J).T @ g)


def _lapack_posv():
    from scipy.linalg import lapack

    return lapack.dposv


_dposv = None


def project_kinematic(J: Array, g: Array, min_pivot_ratio: float = 1e-6) -> tuple[Array, bool]:
    """``(I − Jᵀ (J⁺)ᵀ) g`` through a 6×6 Cholesky solve.

    Parameters
    ----------
    J : numpy.ndarray, shape (m, n), m < n
        Task Jacobian of full row rank (any frame of the end effector).
    g : numpy.ndarray, shape (n,)
    min_pivot_ratio : float
        Smallest ``min(diag L) / max(diag L)`` of the Cholesky factor accepted (its square
        bounds the reciprocal condition number of ``J Jᵀ``); below it ``pinv`` is used.

    Returns
    -------
    tau : numpy.ndarray, shape (n,)
    fallback : bool
        True when the configuration was too close to singular and ``pinv`` was used.
    """
    global _dposv
    if _dposv is None:
        _dposv = _lapack_posv()
    c, x, info = _dposv(J @ J.T, J @ g)
    if info == 0:
        dg = c.diagonal()
        if dg.min() >= min_pivot_ratio * dg.max():
            return g - J.T @ x, False
    return project_pinv(J, g), True


def project_dynamic(J: Array, M_inv: Array, g: Array) -> Array:
    """Dynamically consistent ``(I − Jᵀ J̄ᵀ) g``, ``J̄ = M⁻¹ Jᵀ (J M⁻¹ Jᵀ)⁻¹``.

    Parameters
    ----------
    J : numpy.ndarray, shape (m, n)
    M_inv : numpy.ndarray, shape (n, n)
        Inverse joint-space inertia.
    g : numpy.ndarray, shape (n,)
    """
    global _dposv
    if _dposv is None:
        _dposv = _lapack_posv()
    JMi = J @ M_inv
    _, x, info = _dposv(JMi @ J.T, JMi @ g)
    if info != 0:  # singular: the operational-space inertia's inverse has no Cholesky factor
        x = np.linalg.pinv(JMi @ J.T) @ (JMi @ g)
    return g - J.T @ x


@jit
def null_vector_kernel(J: Array, seed: Array, work: Array, n: Array, min_pivot_ratio: float) -> bool:
    """Unit null vector ``n`` of a 6×7 ``J`` from ``[J; seedᵀ] n = e₇`` (Gaussian elimination,
    partial pivoting, in ``work`` (7, 8)). False when the pivots say ``J`` is near singular
    (``min |pivot| < min_pivot_ratio · max |pivot|``) or the seed is orthogonal to ``n``.
    On success ``seed`` becomes ``n``.
    """
    for r in range(6):
        for c in range(7):
            work[r, c] = J[r, c]
        work[r, 7] = 0.0
    for c in range(7):
        work[6, c] = seed[c]
    work[6, 7] = 1.0
    pmin, pmax = np.inf, 0.0
    for col in range(7):
        p, best = col, abs(work[col, col])
        for r in range(col + 1, 7):
            if abs(work[r, col]) > best:
                p, best = r, abs(work[r, col])
        if best == 0.0:
            return False
        if p != col:
            for c in range(col, 8):
                work[col, c], work[p, c] = work[p, c], work[col, c]
        pmin, pmax = min(pmin, best), max(pmax, best)
        piv = work[col, col]
        for r in range(col + 1, 7):
            f = work[r, col] / piv
            if f != 0.0:
                for c in range(col, 8):
                    work[r, c] -= f * work[col, c]
    if pmin < min_pivot_ratio * pmax:
        return False
    nn = 0.0
    for r in range(6, -1, -1):
        acc = work[r, 7]
        for c in range(r + 1, 7):
            acc -= work[r, c] * n[c]
        n[r] = acc / work[r, r]
        nn += n[r] * n[r]
    inv = 1.0 / np.sqrt(nn)
    for r in range(7):
        n[r] *= inv
        seed[r] = n[r]
    return True


class NullSpaceProjector:
    """``(I − Jᵀ (J⁺)ᵀ) G`` for a 6×7 Jacobian of full rank, through its null vector.

    Stateful: the previous null vector seeds the next solve (:func:`null_vector_kernel`),
    and the work arrays are allocated once.

    Parameters
    ----------
    min_pivot_ratio : float
        Below this pivot ratio (``J`` near singular: the null space is about to become
        two-dimensional) the SVD pseudo-inverse projector is used for that call.

    Attributes
    ----------
    n : numpy.ndarray (7,)
        The unit null vector of the last successful call.
    fallbacks, reseeds : int
        Calls that used ``pinv``; SVD re-seeds of the null vector.
    """

    def __init__(self, min_pivot_ratio: float = 1e-7) -> None:
        self.min_pivot_ratio = float(min_pivot_ratio)
        self.work = np.zeros((7, 8))
        self.seed = np.zeros(7)
        self.seeded = False
        self.n = np.zeros(7)
        self.fallbacks = 0
        self.reseeds = 0

    def reseed(self, J: Array) -> bool:
        """The seed from an SVD (start, or after a failed solve); False when ``J`` has rank < 6."""
        _, sv, vt = np.linalg.svd(J)
        self.reseeds += 1
        if sv[-1] < self.min_pivot_ratio * sv[0]:
            return False
        self.seed[:] = vt[-1]
        self.seeded = True
        return True

    def null_vector(self, J: Array) -> bool:
        """Update :attr:`n` for ``J``; False when ``J`` is too close to singular."""
        if self.seeded and null_vector_kernel(J, self.seed, self.work, self.n, self.min_pivot_ratio):
            return True
        return self.reseed(J) and null_vector_kernel(J, self.seed, self.work, self.n, self.min_pivot_ratio)

    def project(self, J: Array, G: Array) -> tuple[Array, bool]:
        """Project the columns of ``G`` ((7,) or (7, m)) onto the null space of ``J`` (6, 7).

        Returns
        -------
        tau : numpy.ndarray, like ``G``
        fallback : bool
            True when ``J`` was near singular and the SVD pseudo-inverse was used.
        """
        if not self.null_vector(J):
            self.fallbacks += 1
            return project_pinv(J, G), True
        n = self.n
        return np.multiply.outer(n, n @ G), False
