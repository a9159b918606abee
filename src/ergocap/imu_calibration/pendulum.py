"""The composite calibration pendulum of thesis 1.5: geometry, inertia and equation of motion.

Geometry (Table 2). The pendulum is a threaded rod hanging from the pivot, a solid
cylinder threaded coaxially onto its lower end and the IMU case fixed below the
cylinder. Table 2 gives masses and dimensions but not where the parts sit (that is in
Fig. 6, not in the text), so :class:`PendulumGeometry` assumes, unless told otherwise:
the rod's upper end on the pivot axis, the cylinder's lower face flush with the rod's
lower end, and the case against the cylinder's lower face with its 20 mm side along the
rod and its 41 mm side along the pivot axis. Every position can be overridden.

Equation of motion (Eq. 8 with the Coulomb moment of Eq. 5-7, corrected; the
derivation is in ``docs/pendulum.md``)::

    I ω̇ + η ω + m g z_g sin θ + ρ r |f_n| tanh(ω / ω0) = 0

with ``|f_n|`` the pivot reaction force from Newton's second law for the centre of mass,

    |f_n|² = m² [ g² + z_g² (ω⁴ + ω̇²) + 2 g z_g (ω² cos θ + ω̇ sin θ) ]          (exact)
    |f_n|² = m² [ g² + z_g² ω⁴ + 2 g z_g ω² cos θ ]                              (Eq. 7, ω̇ dropped)

θ is the angle from the hanging rest position, positive about the pivot axis x.
The friction moment is written here as a *resistive* magnitude that is added on the
left-hand side, so it always opposes ω (the printed Eq. 7-8 combination, with the minus
sign of Eq. 5 inside ``M_fk``, would make friction drive the motion).

Frames (Eq. 15-16). The pendulum frame PND has x on the pivot axis (so the angular
velocity is ``(ω, 0, 0)``), z along the rod from the pivot towards the IMU (down at rest)
and y = z × x. In it the specific force at distance L from the pivot is
``(0, -g sin θ - L ω̇, -g cos θ - L ω²)``, which is Eq. 16 as printed.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from ..io.files import read_toml_file
from ..io.recording import InputError

__all__ = [
    "PendulumGeometry", "PendulumPart", "PendulumInertia", "PendulumParams", "PendulumMotion",
    "PendulumConfig", "composite_pendulum", "normal_force", "normal_force_eq7", "angular_acceleration",
    "simulate_motion", "mechanical_energy", "small_angle_period", "encoder_angles", "load_pendulum_config",
    "THESIS_RHO", "THESIS_ETA_NMS", "THESIS_ZG_M", "NormalForce", "MotionSensitivity", "motion_sensitivities",
]

Array = NDArray[np.float64]
NormalForce = Literal["eq7", "full"]

#: Thesis Table 3 (mean of six identifications): the default truth of the simulators.
THESIS_RHO = 0.13
THESIS_ETA_NMS = 23.8e-6
THESIS_ZG_M = 0.234


# --------------------------------------------------------------------------------------
# Geometry and inertia (Table 2)
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PendulumGeometry:
    """Masses and dimensions of the composite pendulum (thesis Table 2), SI units.

    Attributes
    ----------
    cylinder_mass_kg, cylinder_diameter_m, cylinder_height_m : float
        Solid cylinder, its axis along the rod.
    pivot_diameter_m : float
        Diameter of the pivot pin (its radius is the friction radius ``r`` of Eq. 5).
    rod_mass_kg, rod_diameter_m, rod_length_m : float
        Threaded rod, modelled as a solid cylinder from the pivot axis downwards.
    imu_mass_kg : float
    imu_size_m : tuple of float
        Case sides along the pivot axis, across the rod (in the swing plane) and along
        the rod.
    cylinder_center_m, imu_center_m : float, optional
        Distances from the pivot axis of the cylinder's and the case's centres; default
        (None) the stacking described in the module docstring.
    """

    cylinder_mass_kg: float = 0.358
    cylinder_diameter_m: float = 0.050
    cylinder_height_m: float = 0.025
    pivot_diameter_m: float = 0.010
    rod_mass_kg: float = 0.102
    rod_diameter_m: float = 0.008
    rod_length_m: float = 0.286
    imu_mass_kg: float = 0.05
    imu_size_m: tuple[float, float, float] = (0.041, 0.034, 0.020)
    cylinder_center_m: float | None = None
    imu_center_m: float | None = None

    def cylinder_center(self) -> float:
        """Pivot-to-cylinder-centre distance (m)."""
        if self.cylinder_center_m is not None:
            return float(self.cylinder_center_m)
        return self.rod_length_m - self.cylinder_height_m / 2

    def imu_center(self) -> float:
        """Pivot-to-case-centre distance (m): the ``L`` of Eq. 16 unless given otherwise."""
        if self.imu_center_m is not None:
            return float(self.imu_center_m)
        return self.rod_length_m + self.imu_size_m[2] / 2


@dataclass(frozen=True)
class PendulumPart:
    """One body of the composite pendulum.

    Attributes
    ----------
    name : str
    mass_kg : float
    center_m : float
        Distance of its centre of mass from the pivot axis, along the rod.
    inertia_cm_kgm2 : float
        Moment of inertia about the axis through its centre parallel to the pivot axis.
    inertia_pivot_kgm2 : float
        ``inertia_cm + m d²`` (parallel-axis theorem).
    formula : str
        The hand formula used, for the printed table.
    """

    name: str
    mass_kg: float
    center_m: float
    inertia_cm_kgm2: float
    inertia_pivot_kgm2: float
    formula: str


@dataclass(frozen=True)
class PendulumInertia:
    """Mass properties of the composite pendulum.

    Attributes
    ----------
    parts : tuple of PendulumPart
    mass_kg : float
        Total mass ``m_t``.
    zg_m : float
        Pivot-to-centre-of-mass distance ``z_g``.
    inertia_pivot_kgm2 : float
        Moment of inertia ``I`` about the pivot axis.
    inertia_cm_kgm2 : float
        About the parallel axis through the centre of mass.
    imu_distance_m : float
        Pivot-to-IMU distance ``L`` (Eq. 16).
    pivot_radius_m : float
    """

    parts: tuple[PendulumPart, ...]
    mass_kg: float
    zg_m: float
    inertia_pivot_kgm2: float
    inertia_cm_kgm2: float
    imu_distance_m: float
    pivot_radius_m: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (SI units in the key names)."""
        return {
            "mass_kg": self.mass_kg, "zg_m": self.zg_m, "inertia_kgm2": self.inertia_pivot_kgm2,
            "inertia_cm_kgm2": self.inertia_cm_kgm2, "imu_distance_m": self.imu_distance_m,
            "pivot_radius_m": self.pivot_radius_m,
            "parts": [asdict(p) for p in self.parts],
        }


def composite_pendulum(geometry: PendulumGeometry | None = None) -> PendulumInertia:
    """Mass, centre of mass and moment of inertia about the pivot of the Table 2 pendulum.

    Parameters
    ----------
    geometry : PendulumGeometry, optional
        Default: Table 2 with the stacking of the module docstring.

    Returns
    -------
    PendulumInertia
    """
    g = geometry or PendulumGeometry()
    rr, lr = g.rod_diameter_m / 2, g.rod_length_m
    R, h = g.cylinder_diameter_m / 2, g.cylinder_height_m
    _, by, bz = g.imu_size_m
    parts = [
        ("rod", g.rod_mass_kg, lr / 2, g.rod_mass_kg * (3 * rr**2 + lr**2) / 12, "m(3r²+l²)/12 + m(l/2)²"),
        ("cylinder", g.cylinder_mass_kg, g.cylinder_center(), g.cylinder_mass_kg * (3 * R**2 + h**2) / 12,
         "m(3R²+h²)/12 + m d²"),
        ("imu_case", g.imu_mass_kg, g.imu_center(), g.imu_mass_kg * (by**2 + bz**2) / 12, "m(b²+c²)/12 + m d²"),
    ]
    out = tuple(PendulumPart(n, m, d, icm, icm + m * d * d, f) for n, m, d, icm, f in parts)
    mt = sum(p.mass_kg for p in out)
    zg = sum(p.mass_kg * p.center_m for p in out) / mt
    ip = sum(p.inertia_pivot_kgm2 for p in out)
    return PendulumInertia(out, mt, zg, ip, ip - mt * zg * zg, g.imu_center(), g.pivot_diameter_m / 2)


# --------------------------------------------------------------------------------------
# Dynamic model (Eq. 5-9, corrected)
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PendulumParams:
    """Parameters of the pendulum's equation of motion.

    Attributes
    ----------
    mass_kg : float
        Total mass ``m_t``.
    inertia_kgm2 : float
        Moment of inertia ``I`` about the pivot axis.
    zg_m : float
        Pivot-to-centre-of-mass distance ``z_g``.
    rho : float
        Coulomb friction coefficient ``ρ`` (dimensionless; 0 gives the viscous-only Eq. 9).
    eta_Nms : float
        Viscous friction coefficient ``η`` (N·m·s).
    pivot_radius_m : float
        Friction radius ``r`` of the pivot (5 mm).
    omega0_rad_s : float
        Width of the tanh that smooths sign(ω) (``1/ω0 = 10 s/rad``).
    g_m_s2 : float
    normal_force : {"eq7", "full"}
        ``"eq7"``: the corrected Eq. 7 (ω̇ terms of Eq. 6 dropped, as in the thesis);
        ``"full"``: the exact pivot force, with ω̇ solved from the implicit equation.
    """

    mass_kg: float
    inertia_kgm2: float
    zg_m: float
    rho: float = THESIS_RHO
    eta_Nms: float = THESIS_ETA_NMS
    pivot_radius_m: float = 0.005
    omega0_rad_s: float = 0.1
    g_m_s2: float = 9.81
    normal_force: NormalForce = "eq7"

    def __post_init__(self) -> None:
        for k in ("mass_kg", "inertia_kgm2", "zg_m", "pivot_radius_m", "omega0_rad_s", "g_m_s2"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{k} must be finite and positive, got {v}")
        for k in ("rho", "eta_Nms"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{k} must be finite and non-negative, got {v}")
        if self.normal_force not in ("eq7", "full"):
            raise ValueError(f"normal_force must be 'eq7' or 'full', got {self.normal_force!r}")

    @classmethod
    def from_inertia(cls, inertia: PendulumInertia | None = None, **kw: Any) -> "PendulumParams":
        """Parameters with mass, inertia, z_g and pivot radius from :func:`composite_pendulum`."""
        pi = inertia or composite_pendulum()
        base = dict(mass_kg=pi.mass_kg, inertia_kgm2=pi.inertia_pivot_kgm2, zg_m=pi.zg_m,
                    pivot_radius_m=pi.pivot_radius_m)
        base.update(kw)
        return cls(**base)

    def with_(self, **kw: Any) -> "PendulumParams":
        """A copy with some fields replaced."""
        return replace(self, **kw)


def normal_force(theta: ArrayLike, omega: ArrayLike, omega_dot: ArrayLike, p: PendulumParams) -> Array:
    """Exact magnitude of the pivot reaction force (Newton's second law on the centre of mass).

    ``|f_n|² = m² [g² + z_g²(ω⁴ + ω̇²) + 2 g z_g (ω² cos θ + ω̇ sin θ)]``.
    """
    th, w, wd = (np.asarray(a, dtype=float) for a in (theta, omega, omega_dot))
    m, g, z = p.mass_kg, p.g_m_s2, p.zg_m
    f2 = g * g + z * z * (w**4 + wd * wd) + 2 * g * z * (w * w * np.cos(th) + wd * np.sin(th))
    return m * np.sqrt(np.maximum(f2, 0.0))


def normal_force_eq7(theta: ArrayLike, omega: ArrayLike, p: PendulumParams) -> Array:
    """Pivot force of the corrected Eq. 7 (ω̇ terms dropped): ``m √(g² + z_g²ω⁴ + 2 g z_g ω² cos θ)``.

    The printed Eq. 7 squares the last term, ``(2 m² g z_g ω² cos θ)²`` (N⁴ next to N²);
    expanding ``(g + z_g ω² cos θ)² + (z_g ω² sin θ)²`` gives it unsquared.
    """
    th, w = np.asarray(theta, dtype=float), np.asarray(omega, dtype=float)
    m, g, z = p.mass_kg, p.g_m_s2, p.zg_m
    return m * np.sqrt(np.maximum(g * g + z * z * w**4 + 2 * g * z * w * w * np.cos(th), 0.0))


def _accel(th: Array, w: Array, m: Any, I: Any, z: Any, rho: Any, eta: Any, r: float, w0: float, g: float,
           full: bool) -> Array:
    """ω̇ of the corrected Eq. 8 (vectorised over states and parameter sets)."""
    s, c = np.sin(th), np.cos(th)
    drive = -(eta * w + m * g * z * s)
    t = rho * r * np.tanh(w / w0)
    w2 = w * w
    base = g * g + z * z * w2 * w2 + 2 * g * z * w2 * c
    wd = (drive - t * m * np.sqrt(np.maximum(base, 0.0))) / I
    if full:
        # |f_n| depends on ω̇ itself; the map ω̇ -> (drive - t|f_n(ω̇)|)/I contracts by
        # ρ r m z_g / I (~2e-3 for Table 2), so three substitutions reach machine precision.
        for _ in range(3):
            f = m * np.sqrt(np.maximum(base + z * z * wd * wd + 2 * g * z * wd * s, 0.0))
            wd = (drive - t * f) / I
    return wd


def _accel_partials(th: Array, w: Array, m: float, I: float, z: float, rho: float, eta: float, r: float, w0: float,
                    g: float, full: bool) -> tuple[Array, Array, Array, Array]:
    """ω̇ and its partial derivatives of the corrected Eq. 8, analytically.

    Returns ``(ω̇, ∂ω̇/∂θ, ∂ω̇/∂ω, ∂ω̇/∂(ρ, η, z_g))``, the last of shape ``(..., 3)``.
    Analytic partials let the sensitivity equations be integrated with the motion
    instead of differencing perturbed solutions (which needs very tight tolerances).
    For the exact pivot force ω̇ is defined implicitly by
    ``I ω̇ = drive - t F(θ, ω, ω̇)``; its partials follow from the implicit function
    theorem: ``∂ω̇/∂p = (∂drive/∂p - ∂t/∂p F - t ∂F/∂p) / (I + t ∂F/∂ω̇)``.
    """
    s, c = np.sin(th), np.cos(th)
    th_ = np.tanh(w / w0)
    t = rho * r * th_
    dt_dw = rho * r * (1 - th_ * th_) / w0
    w2 = w * w
    wd = _accel(th, w, m, I, z, rho, eta, r, w0, g, full)
    if full:
        q = g * g + z * z * (w2 * w2 + wd * wd) + 2 * g * z * (w2 * c + wd * s)
        dq_dth = 2 * g * z * (-w2 * s + wd * c)
        dq_dz = 2 * z * (w2 * w2 + wd * wd) + 2 * g * (w2 * c + wd * s)
        dq_dwd = 2 * z * z * wd + 2 * g * z * s
    else:
        q = g * g + z * z * w2 * w2 + 2 * g * z * w2 * c
        dq_dth = -2 * g * z * w2 * s
        dq_dz = 2 * z * w2 * w2 + 2 * g * w2 * c
        dq_dwd = np.zeros_like(q)
    dq_dw = 4 * z * z * w2 * w + 4 * g * z * w * c
    sq = np.sqrt(np.maximum(q, 1e-300))
    F = m * sq
    dF = m / (2 * sq)  # dF/dq
    den = I + t * dF * dq_dwd
    a_th = (-m * g * z * c - t * dF * dq_dth) / den
    a_w = (-eta - dt_dw * F - t * dF * dq_dw) / den
    a_rho = -(r * th_ * F) / den
    a_eta = -w / den
    a_z = (-m * g * s - t * dF * dq_dz) / den
    return wd, a_th, a_w, np.stack([a_rho, a_eta, a_z], axis=-1)


def angular_acceleration(theta: ArrayLike, omega: ArrayLike, p: PendulumParams) -> Array:
    """Angular acceleration ω̇ from the corrected Eq. 8.

    Parameters
    ----------
    theta, omega : array_like
        Angle from the hanging rest (rad) and angular velocity (rad/s).
    p : PendulumParams

    Returns
    -------
    numpy.ndarray
        ω̇ in rad/s².
    """
    th, w = np.asarray(theta, dtype=float), np.asarray(omega, dtype=float)
    return _accel(th, w, p.mass_kg, p.inertia_kgm2, p.zg_m, p.rho, p.eta_Nms, p.pivot_radius_m,
                  p.omega0_rad_s, p.g_m_s2, p.normal_force == "full")


@dataclass
class PendulumMotion:
    """A pendulum trajectory sampled at ``time_s``.

    Attributes
    ----------
    time_s, theta_rad, omega_rad_s, omega_dot_rad_s2 : numpy.ndarray, shape (N,)
    """

    time_s: Array
    theta_rad: Array
    omega_rad_s: Array
    omega_dot_rad_s2: Array


#: Integration tolerances: tight enough that finite differences of the solution with
#: respect to the parameters are clean (the identification relies on them).
RTOL, ATOL = 1e-10, 1e-12


def simulate_motion(
    p: PendulumParams,
    time_s: ArrayLike,
    theta0_rad: float = math.pi / 2,
    omega0_rad_s: float = 0.0,
    rtol: float = RTOL,
    atol: float = ATOL,
) -> PendulumMotion:
    """Integrate the equation of motion from a state at ``time_s[0]``.

    Parameters
    ----------
    p : PendulumParams
    time_s : array_like, shape (N,)
        Increasing sample times; the initial state holds at ``time_s[0]``.
    theta0_rad, omega0_rad_s : float
        Initial angle (from the hanging rest) and angular velocity.
    rtol, atol : float
        ``solve_ivp`` tolerances (DOP853).

    Returns
    -------
    PendulumMotion
    """
    t = np.asarray(time_s, dtype=float)
    if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("time_s must be 1-D, with at least 2 strictly increasing samples")

    def rhs(_t: float, y: Array) -> Array:
        return np.array([y[1], float(angular_acceleration(y[0], y[1], p))])

    sol = solve_ivp(rhs, (t[0], t[-1]), [theta0_rad, omega0_rad_s], method="DOP853", t_eval=t,
                    rtol=rtol, atol=atol)
    if not sol.success:  # pragma: no cover - smooth ODE
        raise RuntimeError(f"pendulum integration failed: {sol.message}")
    th, w = sol.y
    return PendulumMotion(t, th, w, angular_acceleration(th, w, p))


def _sens_rhs(m: float, I: float, z: float, rho: float, eta: float, r: float, w0: float, g: float, full: bool):
    """Right-hand side of the motion + sensitivity ODE, with scalar ``math`` (the solver calls it
    ~10⁴ times per trace: numpy's per-call overhead on 8-element states would dominate)."""
    sin, cos, tanh, sqrt = math.sin, math.cos, math.tanh, math.sqrt
    mgz = m * g * z

    def rhs(_t: float, y: Array) -> Array:
        th, w, s1, s2, s3, v1, v2, v3 = y
        s, c = sin(th), cos(th)
        h = tanh(w / w0)
        t = rho * r * h
        w2 = w * w
        q = g * g + z * z * w2 * w2 + 2 * g * z * w2 * c
        F = m * sqrt(q if q > 1e-300 else 1e-300)
        drive = -(eta * w + mgz * s)
        wd = (drive - t * F) / I
        if full:
            for _ in range(3):
                qf = q + z * z * wd * wd + 2 * g * z * wd * s
                wd = (drive - t * m * sqrt(qf if qf > 1e-300 else 1e-300)) / I
            q = q + z * z * wd * wd + 2 * g * z * wd * s
            dq_th = 2 * g * z * (-w2 * s + wd * c)
            dq_z = 2 * z * (w2 * w2 + wd * wd) + 2 * g * (w2 * c + wd * s)
            dq_wd = 2 * z * z * wd + 2 * g * z * s
            F = m * sqrt(q if q > 1e-300 else 1e-300)
        else:
            dq_th = -2 * g * z * w2 * s
            dq_z = 2 * z * w2 * w2 + 2 * g * w2 * c
            dq_wd = 0.0
        dq_w = 4 * z * z * w2 * w + 4 * g * z * w * c
        dF = m * m / (2 * F)
        den = I + t * dF * dq_wd
        a_th = (-mgz * c - t * dF * dq_th) / den
        a_w = (-eta - rho * r * (1 - h * h) / w0 * F - t * dF * dq_w) / den
        return np.array([w, wd, v1, v2, v3,
                         a_th * s1 + a_w * v1 - (r * h * F) / den,
                         a_th * s2 + a_w * v2 - w / den,
                         a_th * s3 + a_w * v3 + (-m * g * s - t * dF * dq_z) / den])

    return rhs


@dataclass
class MotionSensitivity:
    """The motion from a release at rest and its derivatives with respect to (ρ, η, z_g, t_r).

    Attributes
    ----------
    theta, omega, omega_dot : numpy.ndarray, shape (N,)
        θ, ω, ω̇ at the requested times (held at the release angle before the release).
    d_theta, d_omega, d_omega_dot : numpy.ndarray, shape (N, 4)
        Partial derivatives with respect to ρ, η (N·m·s), z_g (m) and the release
        instant t_r (s). A later release delays the whole motion, so
        ``∂x/∂t_r = -ẋ`` (the equation is autonomous).
    """

    theta: Array
    omega: Array
    omega_dot: Array
    d_theta: Array
    d_omega: Array
    d_omega_dot: Array


def motion_sensitivities(
    p: PendulumParams,
    time_s: ArrayLike,
    release_s: float,
    theta0_rad: float = math.pi / 2,
    rtol: float = 1e-9,
    atol: float = 1e-11,
) -> MotionSensitivity:
    """Integrate the motion and its forward sensitivities (one ODE solve, analytic partials).

    The state is ``(θ, ω, ∂θ/∂q, ∂ω/∂q)`` for ``q = (ρ, η, z_g)``, with
    ``d/dt ∂ω/∂q = ∂ω̇/∂θ ∂θ/∂q + ∂ω̇/∂ω ∂ω/∂q + ∂ω̇/∂q``. Sensitivities from the
    variational equation are exact derivatives of the integrated solution up to the
    tolerance, so no finite-difference step has to be tuned against the solver's error.

    Parameters
    ----------
    p : PendulumParams
    time_s : array_like, shape (N,)
        Sample times, any order; samples at or before ``release_s`` are held at rest.
    release_s : float
        Release instant (the motion starts at rest at ``theta0_rad`` there).
    theta0_rad : float
    rtol, atol : float
        ``solve_ivp`` (DOP853) tolerances.

    Returns
    -------
    MotionSensitivity
    """
    t = np.asarray(time_s, dtype=float).ravel()
    tau = t - float(release_s)
    n = t.size
    th = np.full(n, float(theta0_rad))
    w = np.zeros(n)
    wd = np.zeros(n)
    dth = np.zeros((n, 4))
    dw = np.zeros((n, 4))
    dwd = np.zeros((n, 4))
    args = (p.mass_kg, p.inertia_kgm2, p.zg_m, p.rho, p.eta_Nms, p.pivot_radius_m, p.omega0_rad_s, p.g_m_s2,
            p.normal_force == "full")
    # Before the release the pendulum is held: ω̇ there is the held value 0, not the
    # free-fall acceleration.
    after = tau > 0
    if after.any():
        order = np.argsort(tau[after])
        ta = tau[after][order]

        sol = solve_ivp(_sens_rhs(*args), (0.0, float(ta[-1])), np.r_[theta0_rad, 0.0, np.zeros(6)], method="DOP853",
                        t_eval=ta, rtol=rtol, atol=atol)
        if not sol.success:  # pragma: no cover - smooth ODE
            raise RuntimeError(f"pendulum integration failed: {sol.message}")
        Y = sol.y.T
        idx = np.flatnonzero(after)[order]
        a, b = Y[:, 0], Y[:, 1]
        wd_a, a_th, a_w, a_q = _accel_partials(a, b, *args)
        th[idx], w[idx], wd[idx] = a, b, wd_a
        Sth, Sw = Y[:, 2:5], Y[:, 5:8]
        dth[idx, :3], dw[idx, :3] = Sth, Sw
        dwd[idx, :3] = a_th[:, None] * Sth + a_w[:, None] * Sw + a_q
        # Release-time derivatives: the motion is x(t - t_r).
        dth[idx, 3] = -b
        dw[idx, 3] = -wd_a
        dwd[idx, 3] = -(a_th * b + a_w * wd_a)
    return MotionSensitivity(th, w, wd, dth, dw, dwd)


def mechanical_energy(theta: ArrayLike, omega: ArrayLike, p: PendulumParams) -> Array:
    """``½ I ω² + m g z_g (1 - cos θ)`` (J), zero at the hanging rest."""
    th, w = np.asarray(theta, dtype=float), np.asarray(omega, dtype=float)
    return 0.5 * p.inertia_kgm2 * w * w + p.mass_kg * p.g_m_s2 * p.zg_m * (1 - np.cos(th))


def small_angle_period(p: PendulumParams) -> float:
    """Small-oscillation period ``2π √(I / (m g z_g))`` (s), without friction."""
    return 2 * math.pi * math.sqrt(p.inertia_kgm2 / (p.mass_kg * p.g_m_s2 * p.zg_m))


def encoder_angles(
    theta_rad: ArrayLike,
    counts_per_rev: int = 4096,
    noise_rad: float = 0.0,
    rng: np.random.Generator | None = None,
) -> Array:
    """What an incremental encoder reports: the angle plus noise, quantised to its counts.

    Parameters
    ----------
    theta_rad : array_like
    counts_per_rev : int
        Resolution (quadrature counts per revolution).
    noise_rad : float
        Standard deviation of added white noise before quantisation.
    rng : numpy.random.Generator, optional
    """
    th = np.asarray(theta_rad, dtype=float)
    if noise_rad > 0:
        th = th + (rng or np.random.default_rng()).normal(0.0, noise_rad, th.shape)
    q = 2 * math.pi / counts_per_rev
    return np.round(th / q) * q


# --------------------------------------------------------------------------------------
# Configuration (PENDULUM.toml)
# --------------------------------------------------------------------------------------
_CONFIG_KEYS = ("mass_kg", "inertia_kgm2", "pivot_radius_m", "omega0_rad_s", "initial_angle_rad", "g_m_s2",
                "zg_m", "imu_distance_m", "normal_force")
_GEOMETRY_KEYS = tuple(PendulumGeometry.__dataclass_fields__)


@dataclass
class PendulumConfig:
    """Known quantities of a pendulum test: everything but the identified ρ, η, z_g.

    Attributes
    ----------
    mass_kg, inertia_kgm2, pivot_radius_m, omega0_rad_s, g_m_s2 : float
    initial_angle_rad : float
        Release angle from the hanging rest (π/2 by default).
    zg_m : float
        Centre-of-mass distance from the geometry (the identification's first guess).
    imu_distance_m : float
        Pivot-to-IMU distance ``L`` of Eq. 16.
    normal_force : {"eq7", "full"}
    source : str
        Where the values came from (file name or ``"Table 2"``).
    """

    mass_kg: float
    inertia_kgm2: float
    pivot_radius_m: float
    omega0_rad_s: float = 0.1
    initial_angle_rad: float = math.pi / 2
    g_m_s2: float = 9.81
    zg_m: float = 0.25
    imu_distance_m: float = 0.296
    normal_force: NormalForce = "eq7"
    source: str = "Table 2"
    geometry: PendulumInertia | None = field(default=None, repr=False)

    @classmethod
    def from_geometry(cls, geometry: PendulumGeometry | None = None) -> "PendulumConfig":
        """Values derived from Table 2 (or the given geometry)."""
        pi = composite_pendulum(geometry)
        return cls(mass_kg=pi.mass_kg, inertia_kgm2=pi.inertia_pivot_kgm2, pivot_radius_m=pi.pivot_radius_m,
                   zg_m=pi.zg_m, imu_distance_m=pi.imu_distance_m, geometry=pi)

    def params(self, rho: float = THESIS_RHO, eta_Nms: float = THESIS_ETA_NMS, zg_m: float | None = None) -> PendulumParams:
        """:class:`PendulumParams` with these known values and the given unknowns."""
        return PendulumParams(mass_kg=self.mass_kg, inertia_kgm2=self.inertia_kgm2,
                              zg_m=self.zg_m if zg_m is None else zg_m, rho=rho, eta_Nms=eta_Nms,
                              pivot_radius_m=self.pivot_radius_m, omega0_rad_s=self.omega0_rad_s,
                              g_m_s2=self.g_m_s2, normal_force=self.normal_force)

    def to_dict(self) -> dict[str, Any]:
        """The known values (no geometry table)."""
        return {k: getattr(self, k) for k in _CONFIG_KEYS} | {"source": self.source}


def load_pendulum_config(path: str | Path | None = None) -> PendulumConfig:
    """Read ``PENDULUM.toml``: top-level keys override the values derived from Table 2.

    Keys: ``mass_kg``, ``inertia_kgm2`` (about the pivot), ``pivot_radius_m``,
    ``omega0_rad_s``, ``initial_angle_rad``, ``g_m_s2``, and also ``zg_m`` (first guess),
    ``imu_distance_m`` and ``normal_force`` (``"eq7"`` or ``"full"``). An optional
    ``[geometry]`` table overrides fields of :class:`PendulumGeometry` (Table 2) before
    the derivation.

    Parameters
    ----------
    path : str or Path, optional
        None: Table 2 only.

    Raises
    ------
    InputError
        Naming the file and the key on unknown keys, non-numbers or non-positive values.
    """
    if path is None:
        return PendulumConfig.from_geometry()
    path = Path(path)
    d = read_toml_file(path, "pendulum config")
    geo = d.pop("geometry", {}) or {}
    if not isinstance(geo, dict):
        raise InputError(f"{path}: [geometry] must be a table")
    bad = [k for k in geo if k not in _GEOMETRY_KEYS]
    if bad:
        raise InputError(f"{path}: [geometry]: unknown key(s) {bad}; known: {list(_GEOMETRY_KEYS)}")
    try:
        geo = {k: (tuple(float(x) for x in v) if k == "imu_size_m" else float(v)) for k, v in geo.items()}
        cfg = PendulumConfig.from_geometry(PendulumGeometry(**geo))
    except (TypeError, ValueError) as e:
        raise InputError(f"{path}: [geometry]: {e}") from None
    bad = [k for k in d if k not in _CONFIG_KEYS]
    if bad:
        raise InputError(f"{path}: unknown key(s) {bad}; known: {list(_CONFIG_KEYS)} and a [geometry] table")
    for k, v in d.items():
        if k == "normal_force":
            if v not in ("eq7", "full"):
                raise InputError(f"{path}: key 'normal_force': expected 'eq7' or 'full', got {v!r}")
            cfg.normal_force = v
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"{path}: key {k!r}: expected a finite number, got {v!r}")
        if k != "initial_angle_rad" and v <= 0:
            raise InputError(f"{path}: key {k!r}: must be positive, got {v!r}")
        setattr(cfg, k, float(v))
    cfg.source = str(path)
    return cfg
