"""The controller as a libfranka client (``pylibfranka``): torque control at the robot's 1 kHz.

Each cycle: ``readOnce`` (blocks until the robot's next state: the robot paces the
loop), :meth:`CobotController.step` on the measured ``q, q̇`` with the human buffer as
it is, ``writeOnce(Torques)``. A Franka in torque mode compensates gravity itself, so
``τ_task`` has no gravity term here. Optionally a virtual hand (``grip``) holds the end
effector where it started, as the operator's left hand would — for runs without an
operator, e.g. against franka-sim.

Measured per run (:class:`ClientReport`): the robot's cycle period (``Duration`` of each
``readOnce``) and wall-clock period, missed cycles (periods of 2 ms or more), the compute
time from state to command sent (``compute_us``), of it the controller's step
(``step_us``) and libfranka's ``writeOnce`` (``write_us``), the end-effector wrench due to ``τ_null`` through both
libfranka's own Jacobian (``zero_jacobian``) and pinocchio's, the watchdog's trips, and
the end-effector drift.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError, InputError
from .controller import CobotController
from .failsafe import WatchdogEvent
from .hand import Grip
from .human_stream import HumanUdpReceiver

__all__ = ["ClientReport", "run_client"]


@dataclass
class ClientReport:
    """What one run measured (SI units; periods in ms)."""

    cycles: int = 0
    duration_s: float = 0.0
    period_ms: dict[str, float] = field(default_factory=dict)
    wall_period_ms: dict[str, float] = field(default_factory=dict)
    compute_us: dict[str, float] = field(default_factory=dict)
    step_us: dict[str, float] = field(default_factory=dict)
    write_us: dict[str, float] = field(default_factory=dict)
    missed_cycles: int = 0
    tau_null_max_Nm: float = 0.0
    ee_wrench_from_tau_null: dict[str, float] = field(default_factory=dict)
    ee_drift_max_mm: float = 0.0
    watchdog: list[dict[str, Any]] = field(default_factory=list)
    last_trip: dict[str, Any] | None = None
    distance_min_m: float | None = None
    gain_max: float = 0.0
    receiver: dict[str, int] | None = None
    human_samples: int = 0
    robot_errors: str | None = None
    libfranka: str = ""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


#: Joint impedance of the move to the start posture (libfranka's examples' gains).
_KP = np.array([600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0])
_KD = np.array([50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0])


def _pct(a: np.ndarray, scale: float) -> dict[str, float]:
    if a.size == 0:
        return {}
    return {"p50": float(np.median(a) * scale), "mean": float(a.mean() * scale), "p99": float(np.percentile(a, 99) * scale),
            "max": float(a.max() * scale)}


def run_client(controller: CobotController, robot_ip: str = "127.0.0.1", duration_s: float = 5.0,
               grip: Grip | None = None, receiver: HumanUdpReceiver | None = None,
               wrench_every: int = 20, move_to: np.ndarray | None = None, move_s: float = 3.0) -> ClientReport:
    """Connect, run torque control for ``duration_s``, stop, and report.

    Parameters
    ----------
    controller : CobotController
        Configured with ``gravity=False`` (the robot compensates gravity).
    robot_ip : str
    duration_s : float
        Robot time to run for.
    grip : Grip, optional
        Virtual hand holding the end effector at its start pose.
    receiver : HumanUdpReceiver, optional
        Polled (non-blocking) every cycle into the controller's buffer, when the human
        stream comes from another process.
    wrench_every : int
        Sample the end-effector wrench (an SVD per sample) every this many cycles.
    move_to : numpy.ndarray (7,), optional
        First bring the robot there in ``move_s`` (min-jerk joint impedance, the avoidance
        not applied), hold 0.5 s, then run the controller for ``duration_s``.

    Raises
    ------
    ConfigError
        pylibfranka missing, or the controller would add gravity.
    InputError
        The robot cannot be reached or refused the connection.
    """
    try:
        import pylibfranka as fr
    except ImportError as e:
        raise ConfigError("the libfranka client needs pylibfranka: pip install 'ergocap[cobot]'") from e
    if controller.config.gravity:
        raise ConfigError("a Franka in torque mode compensates gravity itself: configure the controller with gravity=False")
    panda = controller.panda
    try:
        robot = fr.Robot(robot_ip, fr.RealtimeConfig.kIgnore)
    except Exception as e:  # libfranka's NetworkException and friends
        raise InputError(f"robot {robot_ip}: cannot connect: {e}") from None
    rep = ClientReport(libfranka=getattr(fr, "__version__", ""))
    model = robot.load_model()
    big = [100.0] * 7
    robot.set_collision_behavior(big, big, [100.0] * 6, [100.0] * 6)
    controller.warm_up()
    st = robot.read_once()
    q_start = np.array(st.q, dtype=float)
    q0 = q_start if move_to is None else np.asarray(move_to, dtype=float)
    p0, R0 = panda.ee_pose(q0)
    t_move = 0.0 if move_to is None else move_s + 0.5
    n_move = int(math.ceil(t_move * 1000))
    n_max = int(math.ceil((duration_s + t_move) * 1000)) + 10
    periods = np.zeros(n_max)
    walls = np.zeros(n_max)
    compute = np.zeros(n_max)
    step = np.zeros(n_max)
    write = np.zeros(n_max)
    samples: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    drift = 0.0
    tau_max = 0.0
    events: list[WatchdogEvent] = []
    prev_cb = controller.watchdog.on_event

    def on_event(e: WatchdogEvent) -> None:
        events.append(e)
        if prev_cb is not None:
            prev_cb(e)

    controller.watchdog.on_event = on_event
    trips_seen, trip_at, zero_at, age_at_trip = controller.watchdog.trips, None, None, math.nan
    dmin, kmax = math.inf, 0.0
    ctrl = robot.start_torque_control()
    t_robot = 0.0
    k = 0
    last_wall = time.monotonic()
    try:
        while t_robot < duration_s + t_move and k < n_max:
            state, dur = ctrl.readOnce()
            now = time.monotonic()
            c0 = time.perf_counter()
            if receiver is not None:
                receiver.poll(controller.buffer, now)
            q = np.array(state.q, dtype=float)
            dq = np.array(state.dq, dtype=float)
            s0 = time.perf_counter()
            tau = controller.step(q, dq, now)
            step[k] = time.perf_counter() - s0
            if t_robot < t_move:  # bringing the robot to the start posture: joint impedance only
                x = min(t_robot / move_s, 1.0)
                qd = q_start + (q0 - q_start) * (x ** 3 * (10 - 15 * x + 6 * x * x))
                tau = _KP * (qd - q) - _KD * dq
            elif grip is not None:
                J = panda.ee_jacobian(q)
                v = J @ dq
                F, T, _ = grip.wrench(panda.ee_position, panda.ee_rotation, v[:3], v[3:], p0, R0)
                tau = tau + J.T @ np.concatenate([F, T])
            w0 = time.perf_counter()
            ctrl.writeOnce(fr.Torques(tau.tolist()))
            w1 = time.perf_counter()
            compute[k] = w1 - c0
            write[k] = w1 - w0
            d = dur.to_sec()
            periods[k] = d
            walls[k] = now - last_wall
            last_wall = now
            t_robot += d
            if k < n_move:
                k += 1
                continue
            drift = max(drift, float(np.linalg.norm(panda.ee_position - p0)))
            tau_max = max(tau_max, float(np.abs(controller.tau_null).max()))
            if controller.watchdog.tripped and controller.alpha == 0.0 and zero_at is None and trip_at is not None:
                zero_at = now
            if controller.watchdog.trips != trips_seen:
                trips_seen, trip_at, zero_at, age_at_trip = controller.watchdog.trips, now, None, controller.age_s
                if controller.alpha == 0.0:
                    zero_at = now
            if math.isfinite(controller.distance_m):
                dmin = min(dmin, controller.distance_m)
                kmax = max(kmax, controller.gain)
            if k % wrench_every == 0 and controller.alpha > 0:
                samples.append((np.array(model.zero_jacobian(state), dtype=float).reshape(7, 6).T,
                                panda.ee_jacobian(q), controller.tau_null.copy()))
            k += 1
    except Exception as e:  # a libfranka ControlException (reflex, limits): stop and report it
        rep.robot_errors = f"{type(e).__name__}: {e}"
    finally:
        controller.watchdog.on_event = prev_cb
        try:
            robot.stop()
        except Exception:
            pass
    a = min(max(n_move, 1), k)  # statistics of the avoidance phase only
    rep.cycles = k - a
    rep.duration_s = t_robot - t_move
    rep.period_ms = _pct(periods[a:k], 1e3)
    rep.wall_period_ms = _pct(walls[a:k], 1e3)
    rep.compute_us = _pct(compute[a:k], 1e6)
    rep.step_us = _pct(step[a:k], 1e6)
    rep.write_us = _pct(write[a:k], 1e6)
    rep.missed_cycles = int(np.round(periods[a:k] * 1000).clip(1, None).sum() - (k - a)) if k > a else 0
    rep.tau_null_max_Nm = tau_max
    rep.ee_drift_max_mm = drift * 1e3
    if samples:
        lib = [np.abs(np.linalg.pinv(Jl).T @ t).max() for Jl, _, t in samples]
        own = [np.abs(np.linalg.pinv(Jp).T @ t).max() for _, Jp, t in samples]
        tn = [np.abs(t).max() for _, _, t in samples]
        rep.ee_wrench_from_tau_null = {"samples": len(samples), "tau_null_max_Nm": float(max(tn)),
                                       "max_with_pinocchio_J": float(max(own)),
                                       "max_with_libfranka_J": float(max(lib))}
    rep.watchdog = [e.to_dict() for e in events]
    rep.human_samples = controller.samples_used
    if trip_at is not None:
        rep.last_trip = {"age_of_human_data_ms": age_at_trip * 1e3,
                         "alpha_zero_after_ms": (zero_at - trip_at) * 1e3 if zero_at is not None else None,
                         "alpha_at_end": controller.alpha}
    rep.distance_min_m = dmin if math.isfinite(dmin) else None
    rep.gain_max = kmax
    rep.receiver = ({"received": receiver.received, "malformed": receiver.malformed} if receiver is not None else None)
    return rep
