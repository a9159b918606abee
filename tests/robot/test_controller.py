"""The 1 kHz cycle: same law as the reference path, hold/interpolate, never blocks, watchdog, the
human stream (live pipeline frames, the loopback socket)."""

from __future__ import annotations

import numpy as np
import pytest

from ergocap.robot import (CobotConfig, CobotController, HumanBuffer, HumanSample, NullSpaceParams, Registration,
                           null_space_command)
from ergocap.robot.approach import SimulatedSuit
from ergocap.robot.human_stream import HumanPointMap, HumanUdpReceiver, HumanUdpSender, human_sample_from_frame
from ergocap.robot.live_link import make_packet, make_pipeline
from ergocap.robot.sim import THESIS_Q0

Q0 = np.array(THESIS_Q0)


def _points(panda, q, shift=(0.0, 0.0, 0.0)):
    """VCS points of an operator whose guide point sits on the handle and whose hand is near the elbow."""
    reg = Registration()
    p, R = panda.ee_pose(q)
    elbow = panda.segment_points(q)[1]
    arm_rcs = np.array([elbow + [0.55, 0.35, 0.1], elbow + [0.35, 0.3, 0.0], elbow + [0.2, 0.25, -0.02],
                        elbow + [0.1, 0.2, -0.03]]) + shift
    pts = np.vstack([arm_rcs, p])  # guide on the TCP
    return (pts - p) @ reg.R_RCS_VCS + np.array([0.4, 0.2, 0.3]), arm_rcs  # any VCS origin: re-sync removes it


def _run(ctl, buf, q, pts, n, t0=0.0, push_every=10, counter0=0, stop_push_after=None):
    out = []
    for i in range(n):
        t = t0 + i * 1e-3
        if i % push_every == 0 and (stop_push_after is None or i < stop_push_after):
            buf.push(HumanSample(counter0 + i // push_every, t, t, pts))
        out.append(ctl.step(q, np.zeros(7), t).copy())
    return out


def test_cycle_equals_the_reference_law_and_puts_no_wrench_on_the_tcp(panda):
    buf = HumanBuffer()
    ctl = CobotController(panda, Registration(), buf, CobotConfig(gravity=False))
    pts, arm = _points(panda, Q0)
    _run(ctl, buf, Q0, pts, 600)
    assert ctl.alpha == 1.0 and ctl.compiled
    np.testing.assert_allclose(ctl.arm_RCS, arm, atol=1e-12)  # Eq. 1 re-synced on the handle
    ref = null_space_command(panda, Q0, arm, NullSpaceParams())
    assert ctl.distance_m == pytest.approx(ref.distance_m, abs=1e-12)
    np.testing.assert_allclose(ctl.tau_null, ref.tau_nullspace_Nm, atol=1e-12)
    np.testing.assert_allclose(ctl.tau_c, ref.tau_nullspace_Nm, atol=1e-12)  # no gravity, no damping: τ_c = τ_null
    assert np.abs(ctl.tau_null).max() > 0.01
    J = panda.ee_jacobian(Q0)
    assert np.abs(np.linalg.pinv(J).T @ ctl.tau_null).max() < 1e-12


def test_gravity_damping_and_effort_clip(panda):
    buf = HumanBuffer()
    ctl = CobotController(panda, Registration(), buf, CobotConfig(null_damping_Nms=2.0))
    dq = np.linspace(-0.5, 0.5, 7)
    tau = ctl.step(Q0, dq, 0.0)  # no human data: gravity and the projected damping only
    np.testing.assert_allclose(ctl.tau_task, panda.gravity(Q0), atol=1e-12)
    J = panda.ee_jacobian(Q0)
    N = np.eye(7) - J.T @ np.linalg.pinv(J).T
    np.testing.assert_allclose(ctl.tau_damp, N @ (-2.0 * dq), atol=1e-12)
    np.testing.assert_allclose(tau, panda.gravity(Q0) + N @ (-2.0 * dq), atol=1e-12)
    assert ctl.alpha == 0.0 and np.all(ctl.tau_null == 0)


@pytest.mark.parametrize("projector", ["dynamic", "none"])
def test_other_projectors_in_the_cycle(panda, projector):
    buf = HumanBuffer()
    ctl = CobotController(panda, Registration(), buf,
                          CobotConfig(gravity=False, nullspace=NullSpaceParams(projector=projector)))
    pts, arm = _points(panda, Q0)
    _run(ctl, buf, Q0, pts, 600)
    ref = null_space_command(panda, Q0, arm, NullSpaceParams(projector=projector))
    np.testing.assert_allclose(ctl.tau_null, ref.tau_nullspace_Nm, atol=1e-10)


def test_stream_stop_trips_the_watchdog_and_zeroes_tau_null(panda):
    buf = HumanBuffer()
    ctl = CobotController(panda, Registration(), buf, CobotConfig(gravity=False))
    pts, _ = _points(panda, Q0)
    out = _run(ctl, buf, Q0, pts, 1200, stop_push_after=700)
    norms = np.array([np.abs(t).max() for t in out])
    last_sample = 690  # ms: the last push
    assert norms[last_sample + 50] > 0.01  # 50 ms old: still trusted
    trip = ctl.watchdog.events[-1]
    assert trip.kind == "tripped" and "old" in trip.reason
    assert 0.050 < trip.time_s - last_sample * 1e-3 <= 0.052
    zero = np.flatnonzero(norms[last_sample:] == 0.0)[0] + last_sample
    assert zero * 1e-3 - trip.time_s <= 0.0105  # zero within the 10 ms ramp
    assert np.all(norms[zero:] == 0.0)


def test_interpolate_mode_blends_one_period_behind(panda):
    buf = HumanBuffer()
    ctl = CobotController(panda, Registration(), buf, CobotConfig(gravity=False, stream_mode="interpolate"))
    pts, _ = _points(panda, Q0)
    pts2, _ = _points(panda, Q0, shift=(0.0, 0.01, 0.0))
    buf.push(HumanSample(0, 0.00, 0.00, pts))
    ctl.step(Q0, np.zeros(7), 0.000)
    buf.push(HumanSample(1, 0.01, 0.01, pts2))
    ctl.step(Q0, np.zeros(7), 0.015)  # half a period after the newest: halfway between the two
    a = ctl.arm_RCS.copy()
    hold = CobotController(panda, Registration(), HumanBuffer(), CobotConfig(gravity=False))
    hold.buffer.push(HumanSample(0, 0.0, 0.0, pts))
    hold.step(Q0, np.zeros(7), 0.0)
    b0 = hold.arm_RCS.copy()
    hold.buffer.push(HumanSample(1, 0.01, 0.01, pts2))
    hold.step(Q0, np.zeros(7), 0.015)
    np.testing.assert_allclose(a, 0.5 * (b0 + hold.arm_RCS), atol=1e-12)


def test_live_pipeline_frames_reach_the_controller(panda):
    """The simulated suit's IMU quaternions through the live pipeline and the narrow reader."""
    suit = SimulatedSuit()
    pl = make_pipeline(suit.suit(), suit.body, suit.calibration(), 100.0)
    pm = HumanPointMap(pl.point_names)
    buf = HumanBuffer()
    for k in range(5):
        for f in pl.push(make_packet("op", k / 100, k / 100, suit.segments, suit.quat(k), k)):
            buf.push(human_sample_from_frame(f, pm))
    s = buf.newest
    assert s.counter == 4
    truth = pm.points(suit.truth_positions(0.04))
    np.testing.assert_allclose(s.points_VCS, truth, atol=1e-9)  # calibration and kinematics are exact here
    names = list(pl.point_names)
    w, t = truth[4], np.array([names.index("left_wrist"), names.index("left_fingertip")])
    assert np.linalg.norm(w - suit.truth_positions(0.04)[t[0]]) > 0  # a point between wrist and fingertip


def test_loopback_socket_round_trip_never_blocks():
    rx = HumanUdpReceiver(0)
    tx = HumanUdpSender(rx.port)
    buf = HumanBuffer()
    try:
        assert rx.poll(buf, 0.0) == 0  # nothing waiting: returns at once
        import time

        now = time.monotonic()
        pts = np.arange(15.0).reshape(5, 3)
        tx.send(HumanSample(7, 1.5, now, pts))
        tx.sock.sendto(b"garbage", tx.addr)
        for _ in range(100):
            if rx.poll(buf, time.monotonic()):
                break
            time.sleep(0.001)
        time.sleep(0.01)
        rx.poll(buf, time.monotonic())
        assert buf.newest.counter == 7 and buf.newest.arrival_s == now
        np.testing.assert_array_equal(buf.newest.points_VCS, pts)
        assert rx.malformed == 1
    finally:
        rx.close()
        tx.close()


def test_config_file(tmp_path):
    from ergocap.errors import ConfigError

    p = tmp_path / "cobot.toml"
    p.write_text('stream_mode = "interpolate"\nnull_damping_Nms = 1.5\nfriction_viscous_Nms = [0.1, 0.1, 0.1, 0.1, 0.05, 0.05, 0.05]\n'
                 '[nullspace]\nh = 2.0\nprojector = "dynamic"\n[failsafe]\nmax_age_ms = 30\n')
    c = CobotConfig.load(p)
    assert (c.stream_mode, c.null_damping_Nms, c.nullspace.h, c.nullspace.s, c.nullspace.projector,
            c.failsafe.max_age_ms) == ("interpolate", 1.5, 2.0, 30.0, "dynamic", 30.0)
    assert c.friction_viscous_Nms[4] == 0.05
    p.write_text("[nullspace]\nh = -1\n")
    with pytest.raises(ConfigError, match="h >= 0"):
        CobotConfig.load(p)
    p.write_text("speed = 3\n")
    with pytest.raises(ConfigError, match="unknown keys"):
        CobotConfig.load(p)
