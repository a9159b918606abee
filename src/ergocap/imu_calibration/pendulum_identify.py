"""Grey-box identification of the pendulum's ρ, η and z_g from an encoder angle series (thesis 1.5).

The corrected Eq. 8 is integrated with ``scipy.integrate.solve_ivp`` from the known
release angle at rest, and ``scipy.optimize.least_squares`` fits ρ, η and z_g to the
measured angle (the role of Matlab's ``nlgreyest`` in the thesis). The viscous-only
model of Eq. 9 (ρ = 0) is fitted the same way for comparison by MSE.

Why the fit is set up as it is:

- *Phase wrapping.* Over tens of swings a wrong z_g shifts the phase by whole cycles
  and the angle residual has local minima, so the first guess of z_g comes from the
  measured period of the first swings (large-amplitude period with the complete
  elliptic integral) and the fit first runs on the first few periods, then on all data.
- *Clean Jacobians.* The nominal and the finite-difference-perturbed parameter sets are
  integrated as one ODE system: they share the adaptive step sequence, so the
  differences are smooth in the parameters instead of carrying step-selection noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares
from scipy.special import ellipk

from ..io.recording import InputError
from ..io._text import parse_numbers, read_lines, split_rows
from .pendulum import ATOL, RTOL, PendulumConfig, PendulumParams, _accel

__all__ = ["PendulumIdentification", "identify_pendulum", "read_angles_csv", "check_swing",
           "MIN_SAMPLES", "MIN_PERIODS", "MIN_SWING_RAD", "release_time"]

Array = NDArray[np.float64]

#: Refuse traces with fewer samples than this, or shorter than MIN_PERIODS periods:
#: three parameters need the amplitude decay of more than one swing to separate.
MIN_SAMPLES = 50
MIN_PERIODS = 2.0
#: A trace whose peak-to-peak angle stays below this never swung (held, or not released).
MIN_SWING_RAD = 0.1

# Internal scaling so that the three unknowns are O(1) for the optimiser and the
# finite-difference steps.
_SCALE = np.array([1.0, 1e-5, 0.1])  # rho, eta (N m s), zg (m)
_FD_STEP = 1e-6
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
        residuals assumed).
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
        Estimated release instant (the model starts at rest there; earlier samples are a still lead-in).
    zg_first_guess_m : float
        From the period of the first swings.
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
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready result (the keys of the ``pendulum identify`` output)."""
        return {
            "rho": self.rho, "eta_Nms": self.eta_Nms, "zg_m": self.zg_m,
            "rho_u": self.rho_u, "eta_u_Nms": self.eta_u_Nms, "zg_u_m": self.zg_u_m,
            "mse_full_rad2": self.mse_full_rad2, "mse_viscous_only_rad2": self.mse_viscous_only_rad2,
            "viscous_only": {"eta_Nms": self.viscous_only_eta_Nms, "zg_m": self.viscous_only_zg_m},
            "n_samples": self.n_samples, "duration_s": self.duration_s, "t0_s": self.t0_s,
            "zg_first_guess_m": self.zg_first_guess_m,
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
    """Angle residuals and their Jacobian for a set of free parameters (one ODE solve each)."""

    def __init__(self, t: Array, th: Array, cfg: PendulumConfig, free: Sequence[int], fixed: Array, t_r: float):
        self.t, self.th, self.cfg, self.t_r = t, th, cfg, t_r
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
        k = len(self.free)
        P = k + 1
        sets = np.repeat(self._full(x)[None, :], P, axis=0)
        for j, f in enumerate(self.free):
            sets[j + 1, f] += _FD_STEP
        rho, eta, zg = (sets * _SCALE).T
        c = self.cfg
        full = c.normal_force == "full"

        def rhs(_t: float, y: Array) -> Array:
            th, w = y[:P], y[P:]
            return np.concatenate([w, _accel(th, w, c.mass_kg, c.inertia_kgm2, zg, rho, eta, c.pivot_radius_m,
                                             c.omega0_rad_s, c.g_m_s2, full)])

        y0 = np.concatenate([np.full(P, c.initial_angle_rad), np.zeros(P)])
        sol = solve_ivp(rhs, (self.t_r, self.t[-1]), y0, method="DOP853", t_eval=self.t, rtol=RTOL, atol=ATOL)
        if not sol.success:  # pragma: no cover - smooth ODE
            raise RuntimeError(f"pendulum integration failed: {sol.message}")
        th = sol.y[:P]
        r = th[0] - self.th
        J = ((th[1:] - th[0]) / _FD_STEP).T
        return r, J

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


def _fit(t: Array, th: Array, cfg: PendulumConfig, x0: Array, free: Sequence[int], t_r: float,
         tol: float = 1e-9) -> tuple[Array, Array, Array]:
    lo = np.array([0.0, 0.0, 0.2 * x0[2]])
    hi = np.array([5.0, 1e4, 5.0 * x0[2]])
    free = list(free)
    m = _Model(t, th, cfg, free, x0.copy(), t_r)
    start = np.clip(x0[free], lo[free] + 1e-12, hi[free] - 1e-12)
    res = least_squares(m.fun, start, jac=m.jac, bounds=(lo[free], hi[free]), method="trf",
                        x_scale=1.0, xtol=tol, ftol=tol, gtol=tol, max_nfev=60)
    _STATS["nfev"] = _STATS.get("nfev", 0) + res.nfev
    out = x0.copy()
    out[free] = res.x
    return out, res.fun, res.jac


def _uncertainty(r: Array, J: Array) -> Array:
    n, p = J.shape
    s2 = float(r @ r) / max(n - p, 1)
    try:
        cov = s2 * np.linalg.inv(J.T @ J)
        return np.sqrt(np.clip(np.diag(cov), 0, None))
    except np.linalg.LinAlgError:
        return np.full(p, np.inf)


def identify_pendulum(
    time_s: ArrayLike,
    angle_rad: ArrayLike,
    config: PendulumConfig | None = None,
    where: str = "angles",
    lines: Sequence[int] | None = None,
) -> PendulumIdentification:
    """Identify ρ, η and z_g from an encoder trace of a free swing released at rest.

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
    t_r = release_time(t, th, cfg, zg0, where)
    # Samples before the release are the still lead-in: the model holds them at rest.
    keep = t > t_r
    t, th = t[keep], th[keep]
    x0 = np.array([0.15, 2.0, zg0]) / _SCALE
    # Coarse fit on the first periods (no phase wrapping there), then on everything.
    T = 2 * math.pi * math.sqrt(cfg.inertia_kgm2 / (cfg.mass_kg * cfg.g_m_s2 * zg0))
    head = t <= t[0] + 4 * T
    x = x0
    if head.sum() < t.size:
        x, _, _ = _fit(t[head], th[head], cfg, x, [0, 1, 2], t_r, tol=1e-6)
    x, r, J = _fit(t, th, cfg, x, [0, 1, 2], t_r)
    u = _uncertainty(r, J) * _SCALE
    # Viscous-only (Eq. 9): start from the η that dissipates as much as the fitted
    # Coulomb moment at the trace's mean speed, and the fitted z_g (same period).
    w_mean = max(float(np.mean(np.abs(np.gradient(th, t)))), 1e-3)
    eta_eq = x[1] + x[0] * cfg.pivot_radius_m * cfg.mass_kg * cfg.g_m_s2 / w_mean / _SCALE[1]
    xv = np.array([0.0, eta_eq, x[2]])
    if head.sum() < t.size:
        xv, _, _ = _fit(t[head], th[head], cfg, xv, [1, 2], t_r, tol=1e-6)
    xv, rv, _ = _fit(t, th, cfg, xv, [1, 2], t_r)
    phys = x * _SCALE
    params = cfg.params(rho=float(phys[0]), eta_Nms=float(phys[1]), zg_m=float(phys[2]))
    return PendulumIdentification(
        rho=float(phys[0]), eta_Nms=float(phys[1]), zg_m=float(phys[2]),
        rho_u=float(u[0]), eta_u_Nms=float(u[1]), zg_u_m=float(u[2]),
        mse_full_rad2=float(np.mean(r * r)), mse_viscous_only_rad2=float(np.mean(rv * rv)),
        viscous_only_eta_Nms=float(xv[1] * _SCALE[1]), viscous_only_zg_m=float(xv[2] * _SCALE[2]),
        params=params, config=cfg, n_samples=int(t.size), duration_s=float(t[-1] - t[0]), t0_s=t_r,
        zg_first_guess_m=zg0,
    )
