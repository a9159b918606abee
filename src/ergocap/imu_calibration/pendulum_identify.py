"""Grey-box identification of the pendulum's ρ, η, z_g and release time from an encoder angle series (thesis 1.5).

The corrected Eq. 8 is integrated with ``scipy.integrate.solve_ivp`` from the known
release angle at rest, and ``scipy.optimize.least_squares`` fits ρ, η, z_g and the
release instant to the measured angle (the role of Matlab's ``nlgreyest`` in the
thesis). The viscous-only model of Eq. 9 (ρ = 0) is fitted the same way for comparison
by MSE.

Why the fit is set up as it is:

- *Phase wrapping.* Over tens of swings a wrong z_g shifts the phase by whole cycles
  and the angle residual has local minima, so the first guess of z_g comes from the
  measured period of the first swings (large-amplitude period with the complete
  elliptic integral) and the fit first runs on the first few periods, then on all data.
- *Release time as an unknown.* The release falls between samples; a fixed, slightly
  wrong instant would be absorbed into z_g and the friction with no trace in their
  uncertainty, and the dynamic calibration's references inherit it.
- *Exact Jacobians.* The forward sensitivity equations are integrated with the motion
  (:func:`~ergocap.imu_calibration.pendulum.motion_sensitivities`), one ODE solve per
  iteration; the covariance ``s²(JᵀJ)⁻¹`` of all four unknowns is what the calibration
  propagates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares
from scipy.special import ellipk

from ..io.recording import InputError
from ..io._text import parse_numbers, read_lines, split_rows
from .pendulum import PendulumConfig, PendulumParams, motion_sensitivities

__all__ = ["PendulumIdentification", "identify_pendulum", "read_angles_csv", "check_swing",
           "MIN_SAMPLES", "MIN_PERIODS", "MIN_SWING_RAD", "release_time", "fit_release_time", "PARAM_NAMES"]

Array = NDArray[np.float64]

#: Refuse traces with fewer samples than this, or shorter than MIN_PERIODS periods:
#: three parameters need the amplitude decay of more than one swing to separate.
MIN_SAMPLES = 50
MIN_PERIODS = 2.0
#: A trace whose peak-to-peak angle stays below this never swung (held, or not released).
MIN_SWING_RAD = 0.1

# Internal scaling so that the four unknowns are O(1) for the optimiser.
_SCALE = np.array([1.0, 1e-5, 0.1, 1e-3])  # rho, eta (N m s), zg (m), release time (s)
#: Names of the identified parameters, in the order of :attr:`PendulumIdentification.covariance`.
PARAM_NAMES = ("rho", "eta_Nms", "zg_m", "t0_s")
_STATS: dict[str, int] = {}


@dataclass
class PendulumIdentification:
    """Identified pendulum parameters and the fit quality.

    Attributes
    ----------
    rho, eta_Nms, zg_m : float
        Coulomb coefficient, viscous coefficient and centre-of-mass distance.
    rho_u, eta_u_Nms, zg_u_m : float
        Standard uncertainties from the Jacobian at the solution (``s²(JᵀJ)⁻¹``, white
        residuals assumed), marginal over the other unknowns including the release time.
    mse_full_rad2 : float
        Mean squared angle error of the full model (Coulomb + viscous).
    mse_viscous_only_rad2 : float
        Same for the viscous-only model of Eq. 9, fitted on the same data.
    viscous_only_eta_Nms, viscous_only_zg_m : float
        The parameters of that viscous-only fit.
    params : PendulumParams
        The identified model, ready for :func:`~ergocap.imu_calibration.pendulum.simulate_motion`.
    config : PendulumConfig
    n_samples : int
    duration_s : float
    t0_s : float
        Release instant, fitted with ρ, η, z_g (the model starts at rest there; earlier
        samples are a still lead-in).
    zg_first_guess_m : float
        From the period of the first swings.
    t0_u_s : float
        Standard uncertainty of ``t0_s``.
    covariance : numpy.ndarray, shape (4, 4)
        Covariance of (ρ, η, z_g, t0) in SI units (:data:`PARAM_NAMES`): what
        :func:`~ergocap.imu_calibration.dynamic.calibrate_pendulum` propagates into the
        sensor parameters' uncertainties.
    """

    rho: float
    eta_Nms: float
    zg_m: float
    rho_u: float
    eta_u_Nms: float
    zg_u_m: float
    mse_full_rad2: float
    mse_viscous_only_rad2: float
    viscous_only_eta_Nms: float
    viscous_only_zg_m: float
    params: PendulumParams
    config: PendulumConfig
    n_samples: int
    duration_s: float
    t0_s: float
    zg_first_guess_m: float
    t0_u_s: float = float("nan")
    covariance: Array = field(default_factory=lambda: np.full((4, 4), np.nan))
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready result (the keys of the ``pendulum identify`` output)."""
        return {
            "rho": self.rho, "eta_Nms": self.eta_Nms, "zg_m": self.zg_m,
            "rho_u": self.rho_u, "eta_u_Nms": self.eta_u_Nms, "zg_u_m": self.zg_u_m,
            "mse_full_rad2": self.mse_full_rad2, "mse_viscous_only_rad2": self.mse_viscous_only_rad2,
            "viscous_only": {"eta_Nms": self.viscous_only_eta_Nms, "zg_m": self.viscous_only_zg_m},
            "n_samples": self.n_samples, "duration_s": self.duration_s, "t0_s": self.t0_s,
            "zg_first_guess_m": self.zg_first_guess_m, "t0_u_s": self.t0_u_s,
            "covariance": {"names": list(PARAM_NAMES), "matrix": np.asarray(self.covariance).tolist()},
            "known": self.config.to_dict(),
            "model": "I dw/dt + eta w + m g zg sin(th) + rho r |f_n| tanh(w/w0) = 0, |f_n| "
                     + ("exact" if self.config.normal_force == "full" else "of the corrected Eq. 7"),
        } | self.extra


# --------------------------------------------------------------------------------------
# Input
# --------------------------------------------------------------------------------------
def read_angles_csv(path: str | Path) -> tuple[Array, Array]:
    """Read ``time_s,angle_rad`` (extra columns are ignored) from a CSV file.

    Returns
    -------
    time_s, angle_rad : numpy.ndarray, shape (N,)

    Raises
    ------
    InputError
        Missing columns, non-numbers or NaN/empty cells, non-increasing time (naming
        the file, line and column).
    """
    path = Path(path)
    lines = read_lines(path)
    start = next((i for i, s in enumerate(lines) if s.strip() and not s.lstrip().startswith("#")), None)
    if start is None:
        raise InputError(f"{path}: empty file, expected a header 'time_s,angle_rad'")
    header = [h.strip() for h in lines[start].split(",")]
    for col in ("time_s", "angle_rad"):
        if col not in header:
            raise InputError(f"{path}: line {start + 1}: no column {col!r} in the header {header}")
    rows, nums = split_rows(lines, start + 1, ",", len(header), str(path))
    idx = [header.index("time_s"), header.index("angle_rad")]
    cells = [[r[i] for i in idx] for r in rows]
    a = parse_numbers(cells, nums, ["time_s", "angle_rad"], str(path))
    _check_finite_increasing(a[:, 0], a[:, 1], str(path), nums)
    return a[:, 0], a[:, 1]


def _check_finite_increasing(t: Array, th: Array, where: str, lines: Sequence[int] | None) -> None:
    def at(i: int) -> str:
        return f"line {lines[i]}" if lines is not None else f"sample {i}"

    for name, v in (("time_s", t), ("angle_rad", th)):
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise InputError(f"{where}: {at(int(bad[0]))}: column {name!r} is empty or NaN "
                             f"({bad.size} such samples); the identification needs every sample")
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0)) + 1
        raise InputError(f"{where}: {at(i)}: column 'time_s' does not increase ({t[i]} after {t[i - 1]})")


def check_swing(time_s: Array, angle_rad: Array, config: PendulumConfig, where: str = "angles") -> None:
    """Refuse traces that are too short or never swing (never a silent wrong fit).

    Raises
    ------
    InputError
        Naming ``where`` and what is missing.
    """
    n = angle_rad.size
    if n < MIN_SAMPLES:
        raise InputError(f"{where}: trace too short: {n} samples, need at least {MIN_SAMPLES}")
    ptp = float(np.ptp(angle_rad))
    if ptp < MIN_SWING_RAD:
        raise InputError(f"{where}: the pendulum never swings: the angle spans {ptp:.4f} rad "
                         f"(< {MIN_SWING_RAD} rad); was it released?")
    T = 2 * math.pi * math.sqrt(config.inertia_kgm2 / (config.mass_kg * config.g_m_s2 * config.zg_m))
    dur = float(time_s[-1] - time_s[0])
    if dur < MIN_PERIODS * T:
        raise InputError(f"{where}: trace too short: {dur:.2f} s, need at least {MIN_PERIODS:g} periods "
                         f"(~{MIN_PERIODS * T:.2f} s for this pendulum)")
    crossings = np.flatnonzero(np.signbit(angle_rad[1:]) != np.signbit(angle_rad[:-1]))
    if crossings.size < 2:
        raise InputError(f"{where}: the pendulum never swings through the rest position "
                         f"({crossings.size} zero crossing(s) of angle_rad); angles must be measured "
                         f"from the hanging rest")


def release_time(t: Array, th: Array, cfg: PendulumConfig, zg: float, where: str) -> float:
    """Release instant from the first, parabolic part of the fall: ``θ0 - θ = ½ α0 (t - t_r)²``.

    A trace may hold the pendulum still for a while before the release, and the release
    falls between samples; starting the model at the wrong instant would shift the phase
    of every later swing, which the optimiser would then absorb into z_g and the friction.
    """
    th0 = cfg.initial_angle_rad
    if abs(th[0] - th0) > 0.05:
        raise InputError(f"{where}: the trace starts at {th[0]:.4f} rad but the release angle "
                         f"(initial_angle_rad) is {th0:.4f} rad; set initial_angle_rad in the config")
    alpha0 = cfg.mass_kg * cfg.g_m_s2 * zg * abs(math.sin(th0)) / cfg.inertia_kgm2
    drop = (th0 - th) * (1.0 if math.sin(th0) >= 0 else -1.0)
    first = int(np.argmax(np.abs(drop) > 0.08)) if np.any(np.abs(drop) > 0.08) else th.size
    sel = np.flatnonzero((drop[:first] > 0.01) & (drop[:first] < 0.08))
    if sel.size == 0 or alpha0 < 1e-3:
        return float(t[0])
    tr = float(np.median(t[sel] - np.sqrt(2 * drop[sel] / alpha0)))
    return min(max(tr, float(t[0])), float(t[sel[0]]))


def _zg_from_period(t: Array, th: Array, cfg: PendulumConfig) -> float:
    """z_g from the large-amplitude period of the first swings: ``T = 4 √(I/(m g z)) K(sin²(A/2))``."""
    s = np.signbit(th)
    idx = np.flatnonzero(s[1:] != s[:-1])
    tc = t[idx] - th[idx] * (t[idx + 1] - t[idx]) / (th[idx + 1] - th[idx])  # interpolated crossings
    if tc.size < 3:
        return cfg.zg_m
    est = []
    for k in range(min(tc.size - 2, 6)):
        T = tc[k + 2] - tc[k]
        A = float(np.max(np.abs(th[idx[k] : idx[k + 2] + 1])))
        K = ellipk(math.sin(min(A, 3.0) / 2) ** 2)
        est.append(cfg.inertia_kgm2 / (cfg.mass_kg * cfg.g_m_s2) * (4 * K / T) ** 2)
    return float(np.median(est))


# --------------------------------------------------------------------------------------
# Fit
# --------------------------------------------------------------------------------------
class _Model:
    """Angle residuals and their Jacobian for a set of free parameters (one ODE solve each).

    The Jacobian comes from the forward sensitivity equations integrated with the motion
    (:func:`~ergocap.imu_calibration.pendulum.motion_sensitivities`) and, for the
    release time, from ``∂θ/∂t_r = -ω``: exact derivatives, one solve per iteration.
    """

    def __init__(self, t: Array, th: Array, cfg: PendulumConfig, free: Sequence[int], fixed: Array):
        self.t, self.th, self.cfg = t, th, cfg
        self.free = list(free)
        self.fixed = fixed  # full scaled vector; entries in `free` are overwritten
        self._key: bytes | None = None
        self._r: Array | None = None
        self._J: Array | None = None

    def _full(self, x: Array) -> Array:
        v = self.fixed.copy()
        v[self.free] = x
        return v

    def _solve(self, x: Array) -> tuple[Array, Array]:
        rho, eta, zg, tr = self._full(x) * _SCALE
        p = self.cfg.params(rho=max(float(rho), 0.0), eta_Nms=max(float(eta), 0.0), zg_m=float(zg))
        m = motion_sensitivities(p, self.t, float(tr), self.cfg.initial_angle_rad)
        _STATS["solves"] = _STATS.get("solves", 0) + 1
        return m.theta - self.th, (m.d_theta * _SCALE)[:, self.free]

    def _eval(self, x: Array) -> None:
        key = np.asarray(x, float).tobytes()
        if key != self._key:
            self._r, self._J = self._solve(np.asarray(x, float))
            self._key = key

    def fun(self, x: Array) -> Array:
        self._eval(x)
        assert self._r is not None
        return self._r

    def jac(self, x: Array) -> Array:
        self._eval(x)
        assert self._J is not None
        return self._J


def _fit(t: Array, th: Array, cfg: PendulumConfig, x0: Array, free: Sequence[int], bounds: tuple[Array, Array],
         tol: float = 1e-10) -> tuple[Array, Array, Array]:
    lo, hi = bounds
    free = list(free)
    m = _Model(t, th, cfg, free, x0.copy())
    start = np.clip(x0[free], lo[free] + 1e-9, hi[free] - 1e-9)
    res = least_squares(m.fun, start, jac=m.jac, bounds=(lo[free], hi[free]), method="trf",
                        x_scale=1.0, xtol=tol, ftol=tol, gtol=tol, max_nfev=60)
    _STATS["nfev"] = _STATS.get("nfev", 0) + res.nfev
    out = x0.copy()
    out[free] = res.x
    return out, res.fun, res.jac


def _covariance(r: Array, J: Array) -> Array:
    n, p = J.shape
    s2 = float(r @ r) / max(n - p, 1)
    try:
        return s2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return np.full((p, p), np.inf)


def fit_release_time(
    time_s: ArrayLike,
    angle_rad: ArrayLike,
    params: PendulumParams,
    initial_angle_rad: float,
    t0_guess_s: float,
    iterations: int = 6,
) -> tuple[float, float, Array]:
    """Release instant of a trace with the pendulum parameters held, and how it depends on them.

    Gauss-Newton on the angle residual over ``t_r`` alone. Besides the estimate it
    returns its conditional variance (white residuals) and its sensitivity
    ``∂t̂_r/∂(ρ, η, z_g) = -(jᵀj)⁻¹ jᵀ J_q``, so that a caller can propagate the
    uncertainty of the identified parameters into ``t̂_r`` (Schur complement: the
    marginal variance of a jointly fitted t_r equals this conditional variance plus
    ``g Σ_q gᵀ``).

    Parameters
    ----------
    time_s, angle_rad : array_like, shape (N,)
        Encoder trace from (or before) the release.
    params : PendulumParams
    initial_angle_rad : float
    t0_guess_s : float
        Starting value (e.g. :func:`release_time`).
    iterations : int

    Returns
    -------
    t_r : float
    var_conditional_s2 : float
    sensitivity : numpy.ndarray, shape (3,)
        ``∂t̂_r/∂(ρ, η_Nms, z_g_m)``.
    """
    t = np.asarray(time_s, float)
    th = np.asarray(angle_rad, float)
    tr = float(t0_guess_s)
    keep = t > tr - 0.1
    t, th = t[keep], th[keep]
    for _ in range(iterations):
        m = motion_sensitivities(params, t, tr, initial_angle_rad)
        r = m.theta - th
        j = m.d_theta[:, 3]
        step = -float(j @ r) / float(j @ j)
        tr += step
        if abs(step) < 1e-9:
            break
    m = motion_sensitivities(params, t, tr, initial_angle_rad)
    r = m.theta - th
    j = m.d_theta[:, 3]
    jj = float(j @ j)
    s2 = float(r @ r) / max(r.size - 1, 1)
    return tr, s2 / jj, -(j @ m.d_theta[:, :3]) / jj


def identify_pendulum(
    time_s: ArrayLike,
    angle_rad: ArrayLike,
    config: PendulumConfig | None = None,
    where: str = "angles",
    lines: Sequence[int] | None = None,
) -> PendulumIdentification:
    """Identify ρ, η, z_g and the release instant from an encoder trace of a free swing released at rest.

    Parameters
    ----------
    time_s, angle_rad : array_like, shape (N,)
        Encoder samples; the angle is measured from the hanging rest position, the first
        sample is at (or still before) the release at ``config.initial_angle_rad``.
    config : PendulumConfig, optional
        Known mass, inertia, pivot radius, ω0, g and release angle (default: Table 2).
    where : str
        Name of the data (file) for error messages.
    lines : sequence of int, optional
        File line of each sample, for error messages.

    Returns
    -------
    PendulumIdentification

    Raises
    ------
    InputError
        NaNs, non-increasing time, a trace that is too short or never swings, or a
        first angle far from the configured release angle.
    """
    cfg = config or PendulumConfig.from_geometry()
    t = np.asarray(time_s, dtype=float).ravel()
    th = np.asarray(angle_rad, dtype=float).ravel()
    if t.shape != th.shape:
        raise InputError(f"{where}: time_s has {t.size} samples but angle_rad {th.size}")
    _check_finite_increasing(t, th, where, lines)
    check_swing(t, th, cfg, where)
    zg0 = _zg_from_period(t, th, cfg)
    t_r0 = release_time(t, th, cfg, zg0, where)
    # The release time is fitted (a 4th unknown): the parabolic start only brackets it,
    # and the error of a fixed release instant would shift every later swing, which the
    # fit would absorb into z_g and the friction without any trace in their uncertainty.
    # Samples well before the release are the still lead-in and carry no information.
    keep = t > t_r0 - 0.1
    t, th = t[keep], th[keep]
    x0 = np.array([0.15, 2.0, zg0 / _SCALE[2], t_r0 / _SCALE[3]])
    dt = float(np.median(np.diff(t)))
    lo = np.array([0.0, 0.0, 0.2 * x0[2], (t_r0 - 0.1) / _SCALE[3]])
    hi = np.array([5.0, 1e4, 5.0 * x0[2], (t_r0 + 0.1 + 2 * dt) / _SCALE[3]])
    # Coarse fit on the first periods (no phase wrapping there), then on everything.
    T = 2 * math.pi * math.sqrt(cfg.inertia_kgm2 / (cfg.mass_kg * cfg.g_m_s2 * zg0))
    head = t <= t_r0 + 4 * T
    x = x0
    if head.sum() < t.size:
        x, _, _ = _fit(t[head], th[head], cfg, x, [0, 1, 2, 3], (lo, hi), tol=1e-6)
    x, r, J = _fit(t, th, cfg, x, [0, 1, 2, 3], (lo, hi))
    cov = _covariance(r, J) * np.outer(_SCALE, _SCALE)
    u = np.sqrt(np.clip(np.diag(cov), 0, None))
    # Viscous-only (Eq. 9): start from the η that dissipates as much as the fitted
    # Coulomb moment at the trace's mean speed, and the fitted z_g (same period).
    w_mean = max(float(np.mean(np.abs(np.gradient(th, t)))), 1e-3)
    eta_eq = x[1] + x[0] * cfg.pivot_radius_m * cfg.mass_kg * cfg.g_m_s2 / w_mean / _SCALE[1]
    xv = np.array([0.0, eta_eq, x[2], x[3]])
    if head.sum() < t.size:
        xv, _, _ = _fit(t[head], th[head], cfg, xv, [1, 2, 3], (lo, hi), tol=1e-6)
    xv, rv, _ = _fit(t, th, cfg, xv, [1, 2, 3], (lo, hi), tol=1e-8)
    phys = x * _SCALE
    params = cfg.params(rho=float(phys[0]), eta_Nms=float(phys[1]), zg_m=float(phys[2]))
    return PendulumIdentification(
        rho=float(phys[0]), eta_Nms=float(phys[1]), zg_m=float(phys[2]),
        rho_u=float(u[0]), eta_u_Nms=float(u[1]), zg_u_m=float(u[2]),
        mse_full_rad2=float(np.mean(r * r)), mse_viscous_only_rad2=float(np.mean(rv * rv)),
        viscous_only_eta_Nms=float(xv[1] * _SCALE[1]), viscous_only_zg_m=float(xv[2] * _SCALE[2]),
        params=params, config=cfg, n_samples=int(t.size), duration_s=float(t[-1] - phys[3]), t0_s=float(phys[3]),
        zg_first_guess_m=zg0, t0_u_s=float(u[3]), covariance=cov,
    )
