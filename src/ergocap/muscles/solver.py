"""Static optimisation of one frame: min Σ a² subject to the joint moments (thesis Eq. 8-9, p = 2).

Problem of a frame (built by a model backend, :class:`MomentProblem`)::

    minimise   ½ Σ_i a_i² + ½ Σ_j r_j²
    subject to A a + ρ r = b,      lo ≤ a ≤ hi

``A[j, i]`` is the generalised force of muscle *i* about coordinate *j* per unit of
activation (moment arm × force-length-velocity × maximal isometric force), ``b`` the
inverse-dynamics moments less the muscles' passive forces, and ``r`` one reserve
actuator per coordinate whose moment is ``ρ r`` (``ρ`` =
:attr:`StaticOptimizationConfig.reserve_Nm`, the "optimal force" of OpenSim's reserve
actuators). A small ``ρ`` makes a reserve moment expensive: it only appears, as the
moment the muscles cannot produce, when they cannot meet the joint moment (then the
muscles that help saturate at ``hi``); otherwise it is of order ``ρ² λ`` (≲ 1e-6 N·m at
the default ρ = 0.01 N·m).

Solver: the problem is strictly convex and separable, so its optimum is
``a = clip(Aᵀλ, lo, hi)``, ``r = ρλ`` for the multipliers λ (one per coordinate) that
satisfy ``F(λ) = A clip(Aᵀλ, lo, hi) + ρ² λ − b = 0``. ``F`` is the gradient of a convex
piecewise-quadratic dual function; a semismooth Newton iteration on it (generalised
Jacobian ``A_F A_Fᵀ + ρ² I`` over the muscles strictly inside their bounds, exact line
search on the dual) ends exactly once the active set is right. Warm-started from the
previous frame's λ it usually takes 1-3 iterations of an m×m solve (m = 7 on MyoArm):
an active-set method, not a generic NLP (SLSQP), and exact to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError

__all__ = ["StaticOptimizationConfig", "MomentProblem", "FrameSolution", "solve_frame"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class StaticOptimizationConfig:
    """Settings of the static optimisation.

    Attributes
    ----------
    exponent : float
        Exponent p of the recruitment criterion Σ aᵖ (thesis Eq. 9). Only 2 (the
        thesis's choice, 3.3.2) is implemented: it makes each frame a quadratic
        programme with the exact active-set solution described in the module docstring.
    reserve_Nm : float
        Moment of a reserve actuator at unit control (N·m, or N for a translational
        coordinate). Smaller: reserves used later and more strictly.
    tolerance : float
        Convergence of the moment balance, relative to ``max(1, |b|)``.
    max_iterations : int
    reserve_report_Nm : float
        A frame whose largest reserve moment exceeds this is reported as a moment the
        muscles could not meet.
    """

    exponent: float = 2.0
    reserve_Nm: float = 0.01
    tolerance: float = 1e-10
    max_iterations: int = 60
    reserve_report_Nm: float = 1e-3

    def __post_init__(self) -> None:
        if self.exponent != 2.0:
            raise ConfigError(f"exponent = {self.exponent}: only the quadratic criterion (p = 2, thesis 3.3.2) is "
                              "implemented")
        if not self.reserve_Nm > 0:
            raise ConfigError(f"reserve_Nm = {self.reserve_Nm}: expected a positive moment (reserves keep every "
                              "frame solvable)")
        if not (self.tolerance > 0 and self.max_iterations >= 1 and self.reserve_report_Nm > 0):
            raise ConfigError("tolerance, max_iterations and reserve_report_Nm must be positive")


@dataclass
class MomentProblem:
    """The linear moment balance of one frame.

    Attributes
    ----------
    A : numpy.ndarray, shape (m, n)
        Generalised force of each muscle per unit activation, about each coordinate.
    b : numpy.ndarray, shape (m,)
        Moments the muscles must produce (inverse dynamics less passive muscle forces).
    lower, upper : numpy.ndarray, shape (n,)
        Activation bounds.
    """

    A: Array
    b: Array
    lower: Array
    upper: Array


@dataclass
class FrameSolution:
    """Result of one frame.

    Attributes
    ----------
    activation : numpy.ndarray, shape (n,)
    reserve_Nm : numpy.ndarray, shape (m,)
        Reserve moment per coordinate (what the muscles did not provide).
    multipliers : numpy.ndarray, shape (m,)
        λ, to warm-start the next frame.
    iterations : int
    residual : float
        ``max |A a + reserve − b|`` at the end.
    """

    activation: Array
    reserve_Nm: Array
    multipliers: Array
    iterations: int
    residual: float = field(default=0.0)


def _line_minimum(s: Array, u: Array, lo: Array, hi: Array, c0: float, c1: float) -> float:
    """Exact minimiser t >= 0 of the dual along a direction.

    Along ``λ + t d`` the dual's slope is ``g(t) = u·clip(s + t u) + c0 + c1 t`` with
    ``u = Aᵀd``: piecewise linear and non-decreasing in t, with breakpoints where a
    muscle reaches a bound. Evaluate it at every breakpoint and interpolate its zero.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        tb = np.concatenate([(lo - s) / u, (hi - s) / u])
    tb = np.unique(tb[np.isfinite(tb) & (tb > 0)])
    T = np.concatenate([[0.0], tb])
    C = np.minimum(np.maximum(s[None, :] + T[:, None] * u[None, :], lo), hi)
    g = C @ u + c0 + c1 * T
    k = int(np.searchsorted(g >= 0, True))  # g is non-decreasing: first breakpoint with g >= 0
    if k == 0:
        return 0.0
    if k == T.size:
        # Beyond the last breakpoint g is linear with slope u·u_free + c1 = c1 (all clipped) or more.
        slope = c1 + float(u[(s + T[-1] * u > lo) & (s + T[-1] * u < hi)] @ u[(s + T[-1] * u > lo) & (s + T[-1] * u < hi)])
        return float(T[-1] - g[-1] / slope) if slope > 0 else float(T[-1])
    t0, t1, g0, g1 = T[k - 1], T[k], g[k - 1], g[k]
    return float(t0 - g0 * (t1 - t0) / (g1 - g0)) if g1 > g0 else float(t1)


def solve_frame(problem: MomentProblem, config: StaticOptimizationConfig = StaticOptimizationConfig(),
                warm: Array | None = None) -> FrameSolution:
    """Solve one frame (see the module docstring).

    Parameters
    ----------
    problem : MomentProblem
    config : StaticOptimizationConfig
    warm : numpy.ndarray, shape (m,), optional
        Multipliers of the previous frame.

    Returns
    -------
    FrameSolution

    Raises
    ------
    ValueError
        If the problem holds NaN (the caller skips such frames) or the iteration does
        not converge (it always should: the dual is strictly convex).
    """
    A, b, lo, hi = problem.A, problem.b, problem.lower, problem.upper
    if not (np.isfinite(A).all() and np.isfinite(b).all()):
        raise ValueError("moment problem with NaN: skip the frame")
    m = b.size
    rho2 = config.reserve_Nm ** 2
    lam = np.zeros(m) if warm is None else np.array(warm, float)
    tol = config.tolerance * max(1.0, float(np.max(np.abs(b))) if m else 1.0)
    reg = rho2 * np.eye(m)
    for it in range(config.max_iterations):
        s = A.T @ lam
        a = np.minimum(np.maximum(s, lo), hi)
        F = A @ a + rho2 * lam - b
        res = float(np.max(np.abs(F)))
        if res <= tol:
            return FrameSolution(a, rho2 * lam, lam, it, res)
        Af = A[:, (s > lo) & (s < hi)]
        d = -np.linalg.solve(Af @ Af.T + reg, F)
        # The full step ends the iteration when the active set is right; otherwise an exact
        # line search on the dual.
        u = A.T @ d
        s1 = s + u
        a1 = np.minimum(np.maximum(s1, lo), hi)
        F1 = A @ a1 + rho2 * (lam + d) - b
        if float(np.max(np.abs(F1))) <= tol:
            lam = lam + d
            return FrameSolution(a1, rho2 * lam, lam, it + 1, float(np.max(np.abs(F1))))
        t = _line_minimum(s, u, lo, hi, rho2 * float(d @ lam) - float(d @ b), rho2 * float(d @ d))
        lam = lam + (t if t > 0 else 1.0) * d
    s = A.T @ lam
    a = np.minimum(np.maximum(s, lo), hi)
    res = float(np.max(np.abs(A @ a + rho2 * lam - b)))
    if res > 1e3 * tol:
        raise ValueError(f"static optimisation did not converge in {config.max_iterations} iterations "
                         f"(moment residual {res:.3g})")
    return FrameSolution(a, rho2 * lam, lam, config.max_iterations, res)
