"""The 1 kHz cobot cycle: ``τ_c = τ_task + τ_null`` (thesis 4.3, Eq. 2-4).

One :meth:`CobotController.step` per robot cycle: forward kinematics and the world
Jacobian (one pinocchio call, read through views), the newest human sample registered
into RCS when its counter changes (Eq. 1, translation re-synced from the handle; 100 Hz,
numpy), the fail-safe scale ``α``, then one compiled kernel (:func:`cycle_kernel`): least
distance and witness points, ``∂w/∂q``, the null vector of the Jacobian, the projection
of the avoidance gradient and of the optional null-space damping, and ``τ_task``
(gravity when the robot does not compensate it itself, friction compensation). The
human side is only read (:class:`~ergocap.robot.human_stream.HumanBuffer`), never waited for.

:func:`null_space_command` is the law at one configuration through the same kernels;
``ergocap cobot nullspace`` and the tests use it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ._jit import HAVE_NUMBA, jit
from .distance import HUMAN_SEGMENTS, gradient_kernel, least_distance_kernel
from .failsafe import FAULTS, FailSafeConfig, HumanCheck, Watchdog, WatchdogEvent
from .human_stream import HumanBuffer, HumanSample
from .nullspace import (NullSpaceParams, NullSpaceProjector, null_vector_kernel, project_dynamic, project_pinv,
                        sigmoid_gain)
from .panda import ROBOT_SEGMENTS, PandaModel
from .registration import Registration, register_arm_kernel

__all__ = ["CobotConfig", "CobotController", "NullSpaceCommand", "null_space_command"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class CobotConfig:
    """Everything the cycle is tuned by.

    Attributes
    ----------
    nullspace : NullSpaceParams
    failsafe : FailSafeConfig
    stream_mode : str
        ``"hold"`` the newest human sample, or ``"interpolate"`` between the last two
        (one suit period behind, in RCS).
    gravity : bool
        Add ``g(q)`` to ``τ_task`` (simulation). A Franka in torque mode compensates
        gravity itself: False for the libfranka client.
    friction_viscous_Nms, friction_coulomb_Nm : tuple of 7 floats
        Friction compensation ``b q̇ + c tanh(q̇ / friction_smooth_rad_s)`` for effortless guiding.
    friction_smooth_rad_s : float
    null_damping_Nms : float
        Joint damping projected into the null space (``−N D q̇``): calms the self-motion
        the avoidance starts without resisting the guiding hand.
    clip_to_effort : bool
        Saturate ``τ_c`` at the joint effort limits.
    """

    nullspace: NullSpaceParams = field(default_factory=NullSpaceParams)
    failsafe: FailSafeConfig = field(default_factory=FailSafeConfig)
    stream_mode: str = "hold"
    gravity: bool = True
    friction_viscous_Nms: tuple[float, ...] = (0.0,) * 7
    friction_coulomb_Nm: tuple[float, ...] = (0.0,) * 7
    friction_smooth_rad_s: float = 0.02
    null_damping_Nms: float = 0.0
    clip_to_effort: bool = True

    def __post_init__(self) -> None:
        if self.stream_mode not in ("hold", "interpolate"):
            raise ConfigError(f"cobot config: stream_mode = {self.stream_mode!r}: expected 'hold' or 'interpolate'")
        for k in ("friction_viscous_Nms", "friction_coulomb_Nm"):
            v = getattr(self, k)
            if isinstance(v, (int, float)):
                object.__setattr__(self, k, (float(v),) * 7)
            elif len(v) != 7:
                raise ConfigError(f"cobot config: {k}: expected one number or 7, got {len(v)}")
        if self.null_damping_Nms < 0 or self.friction_smooth_rad_s <= 0:
            raise ConfigError("cobot config: null_damping_Nms must be >= 0 and friction_smooth_rad_s > 0")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "cobot config") -> "CobotConfig":
        """From a mapping with optional ``[nullspace]`` and ``[failsafe]`` tables."""
        d = dict(data)
        ns = NullSpaceParams.from_dict(d.pop("nullspace", None), f"{where}: [nullspace]")
        fs = FailSafeConfig.from_dict(d.pop("failsafe", None), f"{where}: [failsafe]")
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ConfigError(f"{where}: unknown keys {sorted(unknown)}; expected {sorted(cls.__dataclass_fields__)}")
        for k in ("friction_viscous_Nms", "friction_coulomb_Nm"):
            if k in d and not isinstance(d[k], (int, float)):
                d[k] = tuple(float(x) for x in d[k])
        try:
            return cls(nullspace=ns, failsafe=fs, **d)
        except TypeError as e:
            raise ConfigError(f"{where}: {e}") from None

    @classmethod
    def load(cls, path: str | Path) -> "CobotConfig":
        """Read a TOML or JSON cobot configuration file."""
        from ..io.files import read_mapping_file

        return cls.from_dict(read_mapping_file(path, "cobot config file"), where=f"cobot config {path}")


@dataclass
class NullSpaceCommand:
    """The law at one configuration (Eq. 3-4), everything in RCS and SI units."""

    distance_m: float
    gain: float
    grad_w_q: Array
    tau_nullspace_Nm: Array
    robot_point_m: Array
    human_point_m: Array
    robot_segment: str
    human_segment: str
    singular_fallback: bool = False

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``ergocap cobot nullspace``."""
        return {"distance_m": self.distance_m, "gain": self.gain, "grad_w_q": self.grad_w_q.tolist(),
                "tau_nullspace_Nm": self.tau_nullspace_Nm.tolist(), "robot_point_m": self.robot_point_m.tolist(),
                "human_point_m": self.human_point_m.tolist(), "robot_segment": self.robot_segment,
                "human_segment": self.human_segment}


#: Joint whose origin is each robot chain point (joint 2, 4, 6): the number of joints moving it.
_POINT_JOINT = (2, 4, 6)
#: Slots of the kernels' record: the witness fields of :mod:`.distance`, then the gain.
GAIN_SLOT = 11


@jit
def witness_gradient_kernel(J: Array, o2: Array, o4: Array, o6: Array, H: Array, R: Array, rec: Array,
                            grad: Array) -> None:
    """Least distance of the robot chain (joint 2, 4, 6 origins, copied into ``R``) to the
    arm ``H`` (4, 3) into ``rec``, and ``∂w/∂q`` into ``grad``."""
    for k in range(3):
        R[0, k] = o2[k]
        R[1, k] = o4[k]
        R[2, k] = o6[k]
    least_distance_kernel(R, H, rec)
    w = rec[0]
    if w > 1e-9:
        u = np.empty(3)
        for k in range(3):
            u[k] = (rec[5 + k] - rec[8 + k]) / w
        i = int(rec[1])
        gradient_kernel(J, R[i], R[i + 1], _POINT_JOINT[i], _POINT_JOINT[i + 1], rec[3], u, grad)
    else:  # touching: no direction to push along
        grad[:] = 0.0


@jit
def cycle_kernel(J: Array, o2: Array, o4: Array, o6: Array, H: Array, use_human: bool, dq: Array, grav: Array,
                 consts: Array, par: Array, work: Array, state: Array, R: Array, out: Array) -> int:
    """Distance, gradient, gain, kinematic null-space projection and ``τ_c`` of one cycle.

    Few arguments on purpose (each costs the dispatcher a type check): ``consts`` (3, 7)
    = viscous and Coulomb friction, effort limits; ``par`` = ``(h, s, w_mid, α, null
    damping, min pivot ratio, friction smoothing, clip to effort)``; ``work`` (7, 8) the
    elimination workspace; ``state`` (2, 7) = the null-vector seed and the null vector;
    ``out`` (5, 12) = the witness record (+ gain), ``∂w/∂q``, ``τ_null``, ``τ_damp``, ``τ_c``.
    Returns 0, or 1 when the null-vector solve failed (the caller re-seeds or falls back
    to the pseudo-inverse) — then only the record and the gradient are set.
    """
    rec, grad = out[0], out[1]
    h, s, w_mid, alpha, damping = par[0], par[1], par[2], par[3], par[4]
    k = 0.0
    if use_human:
        witness_gradient_kernel(J, o2, o4, o6, H, R, rec, grad)
        k = sigmoid_gain(rec[0], h, s, w_mid)
    else:
        rec[:] = np.nan
        grad[:] = 0.0
    rec[GAIN_SLOT] = k
    n = state[1]
    if not null_vector_kernel(J, state[0], work, n, par[5]):
        return 1
    ng, nd = 0.0, 0.0
    for i in range(7):
        ng += n[i] * grad[i]
        nd -= n[i] * dq[i]
    ng *= alpha * k
    nd *= damping
    for i in range(7):
        tn = n[i] * ng
        td = n[i] * nd
        out[2, i] = tn
        out[3, i] = td
        t = grav[i] + consts[0, i] * dq[i] + consts[1, i] * np.tanh(dq[i] / par[6]) + tn + td
        if par[7] > 0.0:
            t = min(max(t, -consts[2, i]), consts[2, i])
        out[4, i] = t
    return 0


def null_space_command(panda: PandaModel, q: Array, arm_RCS: Array, params: NullSpaceParams,
                       projector: NullSpaceProjector | None = None) -> NullSpaceCommand:
    """Eq. 3-4 for one robot configuration and one right-arm pose.

    Parameters
    ----------
    panda : PandaModel
    q : numpy.ndarray, shape (7,)
    arm_RCS : numpy.ndarray, shape (4, 3)
        Right shoulder, elbow, wrist and hand tip in the robot base frame (m).
    params : NullSpaceParams
    projector : NullSpaceProjector, optional
        Reused across calls (its null vector seeds the next); a fresh one otherwise.
    """
    q = np.ascontiguousarray(q, dtype=float)
    H = np.ascontiguousarray(arm_RCS, dtype=float)
    panda.update(q)
    o = panda.origins
    rec, grad = np.empty(12), np.empty(7)
    witness_gradient_kernel(panda.J_world, o[2], o[4], o[6], H, np.empty((3, 3)), rec, grad)
    k = float(sigmoid_gain(float(rec[0]), params.h, params.s, params.w_mid))
    if params.projector == "dynamic":
        tau, fb = project_dynamic(panda.J_world, panda.mass_matrix_inverse(q), k * grad), False
    elif params.projector == "none":
        tau, fb = k * grad, False
    else:
        tau, fb = (projector or NullSpaceProjector()).project(panda.J_world, k * grad)
    i, j = int(rec[1]), int(rec[2])
    return NullSpaceCommand(float(rec[0]), float(k), grad, np.asarray(tau, dtype=float), rec[5:8].copy(),
                            rec[8:11].copy(), ROBOT_SEGMENTS[i][0], HUMAN_SEGMENTS[j], fb)


class CobotController:
    """The real-time cycle of hand guiding with null-space avoidance.

    Parameters
    ----------
    panda : PandaModel
    registration : Registration
    buffer : HumanBuffer
        Where the human stream publishes (read only here).
    config : CobotConfig
    on_event : callable, optional
        Watchdog events (trips, re-arms).
    clock : callable
        ``time.monotonic``: the clock of the samples' ``arrival_s``.

    Attributes (after each :meth:`step`)
    ----------
    tau_c, tau_null, tau_task, tau_damp, grad : numpy.ndarray (7,)
    alpha, age_s : float
        Fail-safe scale; age of the newest human sample.
    arm_RCS : numpy.ndarray (4, 3)
        The registered right arm used this cycle.
    rec : numpy.ndarray (12,)
        Witness record (:data:`~ergocap.robot.distance.WITNESS_FIELDS`, then the gain);
        read through :attr:`distance_m`, :attr:`gain`, :attr:`robot_point` ...
    """

    def __init__(self, panda: PandaModel, registration: Registration, buffer: HumanBuffer,
                 config: CobotConfig | None = None, on_event: Callable[[WatchdogEvent], None] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.panda = panda
        self.registration = registration
        self.buffer = buffer
        self.config = config or CobotConfig()
        self.clock = clock
        c = self.config
        self.check = HumanCheck(c.failsafe)
        self.watchdog = Watchdog(c.failsafe, on_event)
        self.projector = NullSpaceProjector()
        ns = c.nullspace
        self._par = np.array([ns.h, ns.s, ns.w_mid, 0.0, c.null_damping_Nms, self.projector.min_pivot_ratio,
                              c.friction_smooth_rad_s, 1.0 if c.clip_to_effort else 0.0])
        self._slow = ns.projector != "kinematic"  # dynamic or none: projected in numpy
        self._consts = np.stack([np.array(c.friction_viscous_Nms, dtype=float), np.array(c.friction_coulomb_Nm, dtype=float),
                                 panda.effort_Nm.copy()])
        self._visc, self._coul, self._effort = self._consts  # views
        # The projector's seed and null vector live in one (2, 7) array the kernel takes whole.
        self._state = np.zeros((2, 7))
        self._state[0] = self.projector.seed
        self.projector.seed, self.projector.n = self._state[0], self._state[1]
        self._zeros = np.zeros(7)
        self._R = np.zeros((3, 3))
        self._out = np.zeros((5, 12))
        self.rec = self._out[0]  # views of the kernel's output
        self.rec[:] = np.nan
        self.grad = self._out[1, :7]
        self.tau_null = self._out[2, :7]
        self.tau_damp = self._out[3, :7]
        self.tau_c = self._out[4, :7]
        self.tau_task = np.zeros(7)
        self.arm_RCS = np.full((4, 3), np.nan)
        self._arm_prev = np.full((4, 3), np.nan)
        self._arm_new = np.full((4, 3), np.nan)
        self._fault: str | None = "no human data yet"
        self._fault_code = -1
        self._counter = -1
        self._sample: HumanSample | None = None
        self._prev_sample: HumanSample | None = None
        self.alpha = 0.0
        self.age_s = math.inf
        self.singular_fallbacks = 0
        self.cycles = 0
        self.samples_used = 0
        self.compiled = HAVE_NUMBA

    # -- read-outs of the last cycle ----------------------------------------------------------
    @property
    def distance_m(self) -> float:
        return float(self.rec[0])

    @property
    def gain(self) -> float:
        return float(self.rec[GAIN_SLOT])

    @property
    def robot_segment(self) -> int:
        return -1 if math.isnan(self.rec[1]) else int(self.rec[1])

    @property
    def human_segment(self) -> int:
        return -1 if math.isnan(self.rec[2]) else int(self.rec[2])

    @property
    def robot_point(self) -> Array:
        return self.rec[5:8]

    @property
    def human_point(self) -> Array:
        return self.rec[8:11]

    # -- the human side, at the stream's rate -----------------------------------------------
    def _register(self, sample: HumanSample) -> None:
        """A new sample: Eq. 1 with the translation synced to the handle now, then its check."""
        reg, p = self.registration, self.panda
        self._arm_prev[...] = self._arm_new
        ok = register_arm_kernel(sample.points_VCS, reg.R_RCS_VCS, p.ee_position, p.ee_rotation, reg.handle_offset_m,
                                 reg.resync, reg.r_RCS_VCS_m, self._arm_new)
        code = self.check.code(self._arm_new, sample.sample_time_s) if ok else 5
        if code != self._fault_code:  # the message is built on a change only (the 100 Hz path stays cheap)
            self._fault_code = code
            self._fault = self.check.message(code) if code != 5 else FAULTS[5]
        self.arm_RCS[...] = self._arm_new
        self.samples_used += 1

    def _interpolate(self, age: float) -> None:
        """Interpolate mode: the blend of the last two registered samples one period behind
        (hold mode keeps the newest, set by :meth:`_register`)."""
        s, sp = self._sample, self._prev_sample
        if sp is not None and np.isfinite(self._arm_prev).all():
            period = s.sample_time_s - sp.sample_time_s
            if period > 0.0:
                a = min(max(1.0 + (age - period) / period, 0.0), 1.0)
                np.multiply(self._arm_prev, 1.0 - a, out=self.arm_RCS)
                self.arm_RCS += a * self._arm_new

    # -- the robot cycle -----------------------------------------------------------------------
    def step(self, q: Array, dq: Array, now: float | None = None) -> Array:
        """One control cycle.

        Parameters
        ----------
        q, dq : numpy.ndarray, shape (7,), float64
            Measured joint positions (rad) and velocities (rad/s).
        now : float, optional
            Controller time (``clock()`` when omitted), the clock of the samples' arrival.

        Returns
        -------
        numpy.ndarray, shape (7,)
            ``τ_c`` (N·m), a buffer overwritten by the next call.
        """
        if now is None:
            now = self.clock()
        p, c = self.panda, self.config
        p.update(q)
        newest = self.buffer.state[0]
        if newest is not None and newest.counter != self._counter:
            self._prev_sample, self._sample = self._sample, newest
            self._counter = newest.counter
            self._register(newest)
        age = self.age_s = now - self._sample.arrival_s if self._sample is not None else math.inf
        alpha = self.alpha = self.watchdog.update(now, age, self._fault)
        use_human = self._sample is not None and self._fault is None
        if use_human and c.stream_mode == "interpolate":
            self._interpolate(age)
        self._par[3] = alpha
        grav = p.gravity(q) if c.gravity else self._zeros
        o = p.origins
        args = (p.J_world, o[2], o[4], o[6], self.arm_RCS, use_human, dq, grav, self._consts, self._par,
                self.projector.work, self._state, self._R, self._out)
        if cycle_kernel(*args) != 0 or self._slow:
            if not self._slow and self.projector.reseed(p.J_world) and cycle_kernel(*args) == 0:
                pass  # re-seeded from an SVD: fine again
            else:
                self._slow_path(q, dq, grav, alpha)
        self.tau_task = grav  # pinocchio's gravity buffer (or zeros): valid until the next cycle
        self.cycles += 1
        return self.tau_c

    def _slow_path(self, q: Array, dq: Array, grav: Array, alpha: float) -> None:
        """The dynamically consistent projector, no projector, or a Jacobian too close to singular (pinv)."""
        c, p = self.config, self.panda
        G = np.stack([alpha * self.gain * self.grad, -c.null_damping_Nms * np.asarray(dq, dtype=float)], axis=1)
        if c.nullspace.projector == "dynamic":
            T = project_dynamic(p.J_world, p.mass_matrix_inverse(q), G)
        elif c.nullspace.projector == "none":
            T = G
        else:
            T = project_pinv(p.J_world, G)
            self.singular_fallbacks += 1
        self.tau_null[:] = T[:, 0]
        self.tau_damp[:] = T[:, 1]
        tc = grav + self._visc * dq + self._coul * np.tanh(dq / c.friction_smooth_rad_s) + self.tau_null + self.tau_damp
        if c.clip_to_effort:
            np.clip(tc, -self._effort, self._effort, out=tc)
        self.tau_c[:] = tc

    def warm_up(self) -> None:
        """Compile (or load from the cache) the kernels before the first real cycle."""
        q = (self.panda.lower_rad + self.panda.upper_rad) / 2
        fresh = CobotController(self.panda, self.registration, HumanBuffer(), self.config, clock=self.clock)
        fresh.step(q, np.zeros(7), 0.0)
        self.panda.update(q)
