"""The thesis's test (4.4) in MuJoCo: τ_null ~0 far away, rising within ~0.7 m, mostly on joints
1-3, the end effector held still, the elbow pushed away; the watchdog when the suit stops."""

from __future__ import annotations

import numpy as np
import pytest

from ergocap.robot.approach import ApproachScript
from ergocap.robot.sim import SimConfig, run_sim

SHORT = ApproachScript(rest_s=1.0, reach_s=2.0, hold_s=1.0, back_s=1.5, end_s=0.5)


@pytest.fixture(scope="module")
def result(panda):
    return run_sim(SimConfig(script=SHORT), panda)


def test_reproduces_the_thesis_behaviour(result):
    s = result.summary()
    assert s["distance_m"]["start"] > 0.8  # far away at rest ...
    assert s["tau_null_far_max_Nm"] < 1e-3  # ... and τ_null not active
    act = s["activation"]
    assert 0.6 < act["distance_m"] < 0.75  # rises as the arm comes within ~0.7 m
    assert max(s["tau_null_peak_Nm"]) > 0.1
    assert s["tau_null_share_joints_1_3"] > 0.6  # mostly joints 1-3
    assert s["ee_drift_max_mm"] < 3.0  # end effector still (hand stiffness 600 N/m)
    assert s["elbow_moved_max_m"] > 0.03  # the links moved away ...
    assert s["distance_m"]["min"] > s["distance_m"]["min_if_robot_still"] + 0.01  # ... keeping more distance
    assert s["singular_fallbacks"] == 0 and s["compiled_kernels"]
    assert s["suit_samples_delivered"] == int(SHORT.duration_s * 100)


def test_controller_estimate_matches_the_true_arm(result):
    """The pipeline's kinematics + Eq. 1 re-sync against the simulated truth (the operator stands still;
    the estimate moves with the handle by the end-effector drift only)."""
    from ergocap.robot import least_distance

    i = np.flatnonzero(np.isfinite(result.distance_m))[::500]
    for k in i:
        d_true = least_distance(result.robot_points[k], result.arm_true_RCS[k])[0]
        assert abs(result.distance_m[k] - d_true) < 0.01


def test_suit_stream_stop_trips_and_zeroes_the_command(panda):
    r = run_sim(SimConfig(script=SHORT, stop_stream_at_s=2.5), panda)
    trip = [e for e in r.events if e.kind == "tripped"]
    assert len(trip) == 1 and "old" in trip[0].reason
    assert 2.5 + 0.045 < trip[0].time_s < 2.5 + 0.06
    after = r.time_s > trip[0].time_s + 0.0105
    assert np.abs(r.tau_null[after]).max() == 0.0
    before = (r.time_s > 2.3) & (r.time_s < 2.5)
    assert np.abs(r.tau_null[before]).max() > 0.01
