"""The thesis's test (4.4) in MuJoCo: hand guiding while the right arm approaches the elbow.

Plant: the Panda of example-robot-data in MuJoCo (torque motors, 1 ms steps, fingers
locked, joint damping for the joints' friction). The operator's left hand holds the
handle — a translational and rotational spring-damper from a world-fixed grasp to the
TCP, since the operator stands still — while the simulated suit (:mod:`.approach`)
reaches with the right arm for the robot's elbow. Suit frames (100 Hz, IMU quaternions)
go through the live pipeline (the live pipeline: calibration,
kinematics) and :func:`~ergocap.robot.human_stream.human_sample_from_frame` into the
controller's buffer with a transport latency; the controller (:class:`CobotController`)
commands ``τ_c = g(q) + τ_null + τ_damp`` every millisecond.

Recorded: ``τ_null`` per joint and the distance over time (Fig. 5), the end-effector
drift that ``τ_null`` causes, the distance the arm would have had to a robot that did
not move, and the watchdog's events.
"""

from __future__ import annotations

import math
import tempfile
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from .approach import ApproachScript, SimulatedSuit
from .controller import CobotConfig, CobotController
from .distance import least_distance
from .failsafe import WatchdogEvent
from .hand import Grip
from .human_stream import HumanBuffer, HumanPointMap, human_sample_from_frame
from .nullspace import PROJECTORS
from .panda import PandaModel
from .registration import Registration

__all__ = ["SimConfig", "SimResult", "run_sim", "THESIS_Q0"]

Array = NDArray[np.float64]

#: A hand-guiding posture: handle at the operator's waist, elbow up and turned towards the operator's
#: right arm (its self-motion swings the elbow mostly through joints 1-3, as in the thesis's test).
THESIS_Q0 = (1.07, 0.66, -2.36, -2.24, 0.58, 0.87, 0.785)


@dataclass(frozen=True)
class SimConfig:
    """The scenario.

    Attributes
    ----------
    q0 : tuple of 7 floats
        Initial joint angles (rad).
    dt_s : float
        Control and physics step.
    suit_rate_hz, suit_latency_ms : float
        Suit stream rate and its transport delay to the controller.
    grip : Grip
        The left hand's grip on the handle.
    joint_damping_Nms : float
        The plant's joint friction (viscous).
    handle_RCS_m : tuple of 3 floats
        The handle's grasp point from the TCP at ``q0``, in RCS (towards the operator):
        fixed to the end effector from then on.
    script : ApproachScript
    controller : CobotConfig
    stop_stream_at_s : float or None
        Stop delivering suit frames from then on (the watchdog test).
    """

    q0: tuple[float, ...] = THESIS_Q0
    dt_s: float = 0.001
    suit_rate_hz: float = 100.0
    suit_latency_ms: float = 5.0
    grip: Grip = field(default_factory=Grip)
    joint_damping_Nms: float = 0.5
    handle_RCS_m: tuple[float, float, float] = (0.15, 0.0, 0.0)
    script: ApproachScript = field(default_factory=ApproachScript)
    controller: CobotConfig = field(default_factory=lambda: CobotConfig(null_damping_Nms=0.5))
    stop_stream_at_s: float | None = None

    def with_projector(self, projector: str) -> "SimConfig":
        if projector not in PROJECTORS:
            raise ConfigError(f"projector {projector!r}: expected one of {PROJECTORS}")
        ns = replace(self.controller.nullspace, projector=projector)
        return replace(self, controller=replace(self.controller, nullspace=ns))


@dataclass
class SimResult:
    """Time series of one run (1 kHz) and its scenario."""

    config: SimConfig
    time_s: Array
    q: Array
    tau_null: Array
    tau_c: Array
    distance_m: Array
    gain: Array
    alpha: Array
    ee_m: Array
    ee_rot_err_rad: Array
    robot_points: Array
    robot_witness: Array
    human_witness: Array
    arm_true_RCS: Array
    static_distance_m: Array
    human_points_RCS: Array
    human_point_names: tuple[str, ...]
    human_bones: list[tuple[int, int]]
    events: list[WatchdogEvent]
    stats: dict[str, Any]

    def summary(self) -> dict[str, Any]:
        """The figures the thesis describes, as numbers."""
        s = self.config.script
        t = self.time_s
        far = t < s.rest_s
        d = self.distance_m
        tn = np.abs(self.tau_null)
        act = np.flatnonzero(self.gain > 0.05 * self.config.controller.nullspace.h)
        drift = np.linalg.norm(self.ee_m - self.ee_m[0], axis=1)
        o4 = self.robot_points[:, 1]
        total = tn.sum()
        return {
            "projector": self.config.controller.nullspace.projector,
            "duration_s": float(t[-1] + self.config.dt_s),
            "distance_m": {"start": _f(d[np.flatnonzero(np.isfinite(d))[0]]) if np.isfinite(d).any() else None,
                           "min": _f(np.nanmin(d)), "end": _f(d[-1]),
                           "min_if_robot_still": _f(np.nanmin(self.static_distance_m))},
            "tau_null_far_max_Nm": _f(tn[far].max()) if far.any() else None,
            "tau_null_peak_Nm": [float(x) for x in tn.max(0)],
            "tau_null_share_joints_1_3": float(tn[:, :3].sum() / total) if total > 0 else None,
            "activation": ({"time_s": float(t[act[0]]), "distance_m": float(d[act[0]])} if act.size else None),
            "ee_drift_max_mm": float(drift.max() * 1e3),
            "ee_rotation_drift_max_deg": float(np.degrees(self.ee_rot_err_rad.max())),
            "elbow_moved_max_m": float(np.linalg.norm(o4 - o4[0], axis=1).max()),
            "watchdog": [e.to_dict() for e in self.events],
            **self.stats,
        }


def _f(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def run_sim(config: SimConfig | None = None, panda: PandaModel | None = None) -> SimResult:
    """Run the scenario.

    Parameters
    ----------
    config : SimConfig
    panda : PandaModel, optional
        The controller's model (built when omitted).

    Returns
    -------
    SimResult
    """
    import mujoco

    from .live_link import make_packet, make_pipeline
    from .mjcf import panda_spec

    cfg = config or SimConfig()
    q0 = np.asarray(cfg.q0, dtype=float)
    if q0.shape != (7,):
        raise ConfigError(f"sim: q0 needs 7 joint angles, got {len(cfg.q0)}")
    with tempfile.TemporaryDirectory(prefix="ergocap_panda_") as tmp:
        spec = panda_spec(tmp, joint_damping=cfg.joint_damping_Nms)
        m = spec.compile()
    m.opt.timestep = cfg.dt_s
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    d = mujoco.MjData(m)
    d.qpos[:] = q0
    mujoco.mj_forward(m, d)
    tcp = m.body("panda_hand_tcp").id

    panda = panda or PandaModel()
    p_ee0, R_ee0 = panda.ee_pose(q0)
    reg = Registration(handle_offset_m=R_ee0.T @ np.asarray(cfg.handle_RCS_m, dtype=float))
    buffer = HumanBuffer()
    clock = [0.0]
    ctl = CobotController(panda, reg, buffer, cfg.controller, clock=lambda: clock[0])
    ctl.warm_up()

    # The operator: placed so that the left grasp point is on the handle at the start.
    suit = SimulatedSuit(cfg.script, rate_hz=cfg.suit_rate_hz)
    names, rest = suit.rest_positions()
    pmap = HumanPointMap(names, reg.guide)
    guide0 = pmap.points(rest)[4]
    r0 = reg.handle_position(p_ee0, R_ee0) - reg.R_RCS_VCS @ guide0
    robot0 = panda.segment_points(q0)
    suit.aim_at(reg.R_RCS_VCS.T @ (robot0[1] - r0))  # reach for the elbow (joint 4 origin)
    pipeline = make_pipeline(suit.suit(), suit.body, suit.calibration(), cfg.suit_rate_hz)
    pmap = HumanPointMap(pipeline.point_names, reg.guide)

    n = int(round(cfg.script.duration_s / cfg.dt_s))
    every = int(round(1.0 / (cfg.suit_rate_hz * cfg.dt_s)))
    lat = cfg.suit_latency_ms * 1e-3
    log = {k: np.full((n,) + shape, np.nan) for k, shape in {
        "q": (7,), "tau_null": (7,), "tau_c": (7,), "distance": (), "gain": (), "alpha": (), "ee": (3,),
        "rot": (), "robot": (3, 3), "rw": (3,), "hw": (3,), "arm": (4, 3), "static": (),
        "body": (len(pipeline.point_names), 3)}.items()}
    pending: deque = deque()
    p_star = reg.handle_position(p_ee0, R_ee0)
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    arm_true = np.full((4, 3), np.nan)
    body_true = np.full((len(pipeline.point_names), 3), np.nan)
    static = math.nan
    delivered = 0
    events: list[WatchdogEvent] = []
    ctl.watchdog.on_event = events.append
    for step in range(n):
        t = step * cfg.dt_s
        clock[0] = t
        if step % every == 0:
            k = step // every
            pkt = make_packet("operator", k / cfg.suit_rate_hz, t + lat, suit.segments, suit.quat(k), k)
            pending.append(pkt)
            truth = suit.truth_positions(k / cfg.suit_rate_hz)
            arm_true = pmap.points(truth)[:4] @ reg.R_RCS_VCS.T + r0
            body_true = truth @ reg.R_RCS_VCS.T + r0
            static = least_distance(robot0, arm_true)[0]
        while pending and pending[0].arrival_time_s <= t + 1e-12:
            pkt = pending.popleft()
            if cfg.stop_stream_at_s is not None and pkt.sample_time_s >= cfg.stop_stream_at_s:
                continue
            for f in pipeline.push(pkt):
                s = human_sample_from_frame(f, pmap)
                if s is not None:
                    buffer.push(s)
                    delivered += 1
        q = d.qpos.copy()
        dq = d.qvel.copy()
        tau = ctl.step(q, dq, t)
        d.ctrl[:] = tau
        # The left hand on the handle: spring-damper to the world-fixed grasp.
        R = d.xmat[tcp].reshape(3, 3)
        p = d.xpos[tcp] + R @ reg.handle_offset_m
        mujoco.mj_jac(m, d, jacp, jacr, p, tcp)
        v, w = jacp @ dq, jacr @ dq
        F, T, rv = cfg.grip.wrench(p, R, v, w, p_star, R_ee0)
        d.qfrc_applied[:] = 0.0
        mujoco.mj_applyFT(m, d, F, T, p, tcp, d.qfrc_applied)
        log["q"][step] = q
        log["tau_null"][step] = ctl.tau_null
        log["tau_c"][step] = tau
        log["distance"][step] = ctl.distance_m
        log["gain"][step] = ctl.gain
        log["alpha"][step] = ctl.alpha
        log["ee"][step] = d.xpos[tcp]
        log["rot"][step] = float(np.linalg.norm(rv))
        log["robot"][step] = (panda.origins[2], panda.origins[4], panda.origins[6])
        log["rw"][step] = ctl.robot_point
        log["hw"][step] = ctl.human_point
        log["arm"][step] = arm_true
        log["static"][step] = static
        log["body"][step] = body_true
        mujoco.mj_step(m, d)
    stats = {"suit_samples_delivered": delivered, "controller_cycles": ctl.cycles,
             "singular_fallbacks": ctl.singular_fallbacks, "compiled_kernels": ctl.compiled}
    return SimResult(cfg, np.arange(n) * cfg.dt_s, log["q"], log["tau_null"], log["tau_c"], log["distance"],
                     log["gain"], log["alpha"], log["ee"], log["rot"], log["robot"], log["rw"], log["hw"], log["arm"],
                     log["static"], log["body"], tuple(pipeline.point_names), list(pipeline.bones), events, stats)
