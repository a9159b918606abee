#!/usr/bin/env python3
"""One 1 kHz cobot cycle (distance, gradient, projector, torque) against the plain numpy way.

    python benchmarks/cobot_cycle.py [--cycles 20000] [--warmup 2000]

A smooth joint trajectory around the test's posture and a right arm sweeping from 1 m to
touching the robot's elbow, the suit publishing at 100 Hz (every tenth cycle registers a
new sample: Eq. 1, plausibility check). Both sides compute the same command
``τ_c = g(q) + k N ∂w/∂q + N (−D q̇)`` on the same inputs:

- ours: ``CobotController.step`` — one pinocchio ``computeJointJacobians`` read through
  views, then one numba kernel (six segment pairs, ``∂w/∂q`` from the WORLD Jacobian, the
  Jacobian's null vector by a seeded 7×7 solve, projection, τ assembly); no allocation in
  the robot path;
- the peer, "the plain numpy way": pinocchio FK and joint Jacobians as new arrays, the six
  pairs as one vectorised numpy closed form, ``∂w/∂q`` from ``getJointJacobian``, the TCP
  Jacobian from ``computeFrameJacobian`` and ``N = I − Jᵀ pinv(J)ᵀ`` with numpy's SVD pinv.

Each call is timed with ``perf_counter_ns`` (wall: what the robot sees) and
``thread_time_ns`` (this thread's CPU time: without the time a shared machine's scheduler
gave to other processes) after a warm-up, garbage collection on; the load average is
recorded with the machine.
Also timed alone: numpy ``pinv`` of the 6×7 Jacobian, the Cholesky projector
(``project_kinematic``: ``J Jᵀ`` solved by LAPACK ``dposv``), the null-vector projector, and
the compiled kernel. The two commands are compared on every cycle. ``--fifo 80`` runs the
whole benchmark under the real-time scheduler, as a robot controller process runs (libfranka
asks for it); the default is the ordinary scheduler. Prints ONE JSON line.
"""

from __future__ import annotations

import argparse
import gc
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import emit, machine, percentiles  # noqa: E402


def _trajectory(n: int, q0: np.ndarray, seed: int):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    f = rng.uniform(0.1, 0.4, 7)
    ph = rng.uniform(0, 2 * np.pi, 7)
    q = q0 + 0.15 * np.sin(2 * np.pi * f * t[:, None] + ph)
    dq = 0.15 * 2 * np.pi * f * np.cos(2 * np.pi * f * t[:, None] + ph)
    return t, q, dq


def _human(panda, reg, q0: np.ndarray, k: int) -> np.ndarray:
    """VCS points (5, 3) of sample k: a right arm sweeping towards the elbow and back, guide on the TCP."""
    p, R = panda.ee_pose(q0)
    elbow = panda.segment_points(q0)[1]
    x = 0.5 + 0.5 * np.cos(2 * np.pi * k / 400.0)  # 4 s period at 100 Hz: 1 = far, 0 = at the elbow
    hand = elbow + np.array([0.05, 0.12, 0.0]) + x * np.array([0.6, 0.5, 0.2])
    d = np.array([0.9, 0.4, 0.3])
    d /= np.linalg.norm(d)
    arm = np.array([hand + 0.76 * d, hand + 0.45 * d, hand + 0.19 * d, hand])
    pts = np.vstack([arm, reg.handle_position(p, R)])
    return (pts - p) @ reg.R_RCS_VCS  # any VCS origin: the re-sync puts the guide on the handle


def _plain_numpy(pin, model, data, fid, reg, q, dq, pts, h, s, w_mid, D):
    """The same command written the direct way (new arrays everywhere, SVD pinv)."""
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    ee = data.oMf[fid]
    r = ee.translation - reg.R_RCS_VCS @ pts[4]
    H = pts[:4] @ reg.R_RCS_VCS.T + r
    O = np.array([data.oMi[2].translation, data.oMi[4].translation, data.oMi[6].translation])
    P1 = np.repeat(O[:2], 3, axis=0)
    D1 = np.repeat(O[1:] - O[:2], 3, axis=0)
    P2 = np.tile(H[:3], (2, 1))
    D2 = np.tile(H[1:] - H[:3], (2, 1))
    rr = P1 - P2
    a = (D1 * D1).sum(1)
    e = (D2 * D2).sum(1)
    f = (D2 * rr).sum(1)
    c = (D1 * rr).sum(1)
    b = (D1 * D2).sum(1)
    den = a * e - b * b
    sf = np.where(den > 1e-12 * a * e, np.clip((b * f - c * e) / np.where(den > 0, den, 1.0), 0, 1), 0.0)
    tf = (b * sf + f) / e
    lo, hi = tf < 0, tf > 1
    sf = np.where(lo, np.clip(-c / a, 0, 1), np.where(hi, np.clip((b - c) / a, 0, 1), sf))
    tf = np.clip(tf, 0, 1)
    V = rr + D1 * sf[:, None] - D2 * tf[:, None]
    dist = np.sqrt((V * V).sum(1))
    i = int(np.argmin(dist))
    w = dist[i]
    u = V[i] / w
    ja, jb = (2, 4) if i < 3 else (4, 6)
    Ja = pin.getJointJacobian(model, data, ja, pin.LOCAL_WORLD_ALIGNED)[:3]
    Jb = pin.getJointJacobian(model, data, jb, pin.LOCAL_WORLD_ALIGNED)[:3]
    grad = ((1 - sf[i]) * Ja + sf[i] * Jb).T @ u
    k = h / (1 + np.exp(s * (w - w_mid)))
    J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
    N = np.eye(7) - J.T @ np.linalg.pinv(J).T
    g = pin.computeGeneralizedGravity(model, data, q)
    return g + k * (N @ grad) + N @ (-D * dq)


def _time(fn, n: int, cpu: list | None = None) -> np.ndarray:
    """Wall time of each call (µs); with ``cpu`` also this thread's CPU time of each call, which
    leaves out the time the scheduler gave to other processes (the machine may be shared)."""
    out = np.empty(n, dtype=np.int64)
    cout = np.empty(n, dtype=np.int64)
    clock, tclock = time.perf_counter_ns, time.thread_time_ns
    for i in range(n):
        c0 = tclock()
        t0 = clock()
        fn(i)
        out[i] = clock() - t0
        cout[i] = tclock() - c0
    if cpu is not None:
        cpu.append(cout / 1e3)
    return out / 1e3  # µs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=20000)
    ap.add_argument("--peer-cycles", type=int, default=5000)
    ap.add_argument("--warmup", type=int, default=2000, help="cycles before timing (>= 500: the watchdog arms and ramps up)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--fifo", type=int, default=0,
                    help="run under SCHED_FIFO at this priority (as a robot controller runs; needs root), 0: normal")
    a = ap.parse_args(argv)
    import os

    sched = "SCHED_OTHER"
    if a.fifo:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(a.fifo))
        sched = f"SCHED_FIFO {a.fifo}"

    import pinocchio as pin

    from ergocap.robot import CobotConfig, CobotController, HumanBuffer, HumanSample, PandaModel, Registration
    from ergocap.robot.controller import cycle_kernel
    from ergocap.robot.nullspace import NullSpaceProjector, project_kinematic
    from ergocap.robot.sim import THESIS_Q0

    panda = PandaModel()
    reg = Registration()
    cfg = CobotConfig(null_damping_Nms=0.5, clip_to_effort=False)
    ns = cfg.nullspace
    buf = HumanBuffer()
    ctl = CobotController(panda, reg, buf, cfg)
    q0 = np.array(THESIS_Q0)
    n = a.warmup + max(a.cycles, a.peer_cycles)
    t, Q, DQ = _trajectory(n, q0, a.seed)
    human = [_human(panda, reg, q0, k) for k in range(n // 10 + 1)]
    for h_ in human:
        h_.setflags(write=False)

    # --- ours ---------------------------------------------------------------------------------
    ours_tau = np.empty((n, 7))
    tau_null_max = [0.0]
    ctl.warm_up()

    def ours(i: int) -> None:
        if i % 10 == 0:
            buf.push(HumanSample(i // 10, t[i], t[i], human[i // 10]))
        ours_tau[i] = ctl.step(Q[i], DQ[i], t[i])
        tau_null_max[0] = max(tau_null_max[0], abs(ctl.tau_null).max())

    for i in range(a.warmup):
        ours(i)
    off = a.warmup
    cpu: list = []
    ours_us = _time(lambda i: ours(off + i), a.cycles, cpu)

    # --- the plain numpy way ------------------------------------------------------------------
    model, data = panda.model, panda.model.createData()
    fid = panda.ee_frame_id
    peer_tau = np.empty((n, 7))

    def peer(i: int) -> None:
        peer_tau[i] = _plain_numpy(pin, model, data, fid, reg, Q[i], DQ[i], human[i // 10], ns.h, ns.s, ns.w_mid,
                                   cfg.null_damping_Nms)

    for i in range(min(500, n - off)):
        peer(off + i)
    peer_us = _time(lambda i: peer(off + i), a.peer_cycles, cpu)
    m = min(a.cycles, a.peer_cycles)
    # The peer registers every cycle with the EE of that cycle, ours when a sample arrives: compare
    # on the cycles where a sample arrived (same inputs exactly).
    idx = np.arange(off, off + m)
    idx = idx[idx % 10 == 0]
    diff = float(np.abs(ours_tau[idx] - peer_tau[idx]).max())

    # --- components -----------------------------------------------------------------------------
    panda.update(Q[off])
    J = panda.J_world.copy()
    G = np.random.default_rng(1).normal(size=(7, 2))
    proj = NullSpaceProjector()
    proj.project(J, G)
    comp_n = 5000
    comp = {
        "numpy_pinv_6x7": percentiles(_time(lambda i: np.linalg.pinv(J), comp_n)),
        "cholesky_projector": percentiles(_time(lambda i: project_kinematic(J, G), comp_n)),
        "null_vector_projector": percentiles(_time(lambda i: proj.project(J, G), comp_n)),
        "pinocchio_computeJointJacobians": percentiles(_time(lambda i: panda.update(Q[off + i % (n - off)]), comp_n)),
    }
    o = panda.origins
    args = (panda.J_world, o[2], o[4], o[6], ctl.arm_RCS, True, DQ[off], panda.gravity(Q[off]), ctl._consts,
            ctl._par, ctl.projector.work, ctl._state, ctl._R, ctl._out)
    comp["compiled_kernel_alone"] = percentiles(_time(lambda i: cycle_kernel(*args), comp_n))
    gc.collect()

    po, pp = percentiles(ours_us, (50, 90, 99, 99.9)), percentiles(peer_us, (50, 90, 99, 99.9))
    emit({
        "benchmark": "cobot_cycle",
        "cycles": a.cycles, "peer_cycles": a.peer_cycles,
        "ours_us": {**po, "max": float(ours_us.max()), "mean": float(ours_us.mean())},
        "plain_numpy_us": {**pp, "max": float(peer_us.max()), "mean": float(peer_us.mean())},
        "ours_cpu_us": percentiles(cpu[0], (50, 90, 99, 99.9)),
        "plain_numpy_cpu_us": percentiles(cpu[1], (50, 90, 99, 99.9)),
        "ratio_p50": pp["p50"] / po["p50"], "ratio_p99": pp["p99"] / po["p99"],
        "floor_p99_us": 50.0, "floor_met": po["p99"] <= 50.0,
        "components_us": comp,
        "max_tau_difference_Nm": diff,
        "tau_null_max_Nm": float(tau_null_max[0]),  # the avoidance was active during the timing
        "compiled": ctl.compiled,
        "scheduler": sched,
        "machine": machine(),
    })
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
