"""Human-robot registration (thesis 4.2, Eq. 1): the calibration pose, the re-sync, a measured yaw."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ergocap.errors import CalibrationError, InputError
from ergocap.robot import Registration, fit_registration
from ergocap.robot.registration import register_arm_kernel
from ergocap.rotations import as_matrix, from_axis_angle


def test_calibration_pose_is_a_half_turn_about_z():
    reg = Registration()
    # The operator faces the robot: VCS anterior (x) is RCS −x, VCS left (y) is RCS −y, up stays up.
    np.testing.assert_allclose(reg.R_RCS_VCS @ [1, 0, 0], [-1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(reg.R_RCS_VCS @ [0, 1, 0], [0, -1, 0], atol=1e-15)
    np.testing.assert_allclose(reg.R_RCS_VCS @ [0, 0, 1], [0, 0, 1], atol=1e-15)


def test_resync_puts_the_guiding_hand_on_the_handle_and_moves_the_arm_rigidly():
    rng = np.random.default_rng(0)
    reg = Registration(handle_offset_m=[0.0, 0.0, 0.05])
    pts = rng.normal(size=(5, 3))
    ee_p, ee_R = rng.normal(size=3), as_matrix(from_axis_angle(rng.normal(size=3), 0.7))
    handle = reg.handle_position(ee_p, ee_R)
    np.testing.assert_allclose(handle, ee_p + ee_R @ [0, 0, 0.05])
    r = reg.translation(pts[4], handle)
    all_rcs = reg.to_rcs(pts, r)
    np.testing.assert_allclose(all_rcs[4], handle, atol=1e-14)  # Eq. 1 with the synced translation
    arm = np.empty((4, 3))
    assert register_arm_kernel(pts, reg.R_RCS_VCS, ee_p, ee_R, reg.handle_offset_m, True, reg.r_RCS_VCS_m, arm)
    np.testing.assert_allclose(arm, all_rcs[:4], atol=1e-14)  # the cycle's kernel is the same Eq. 1
    # Distances within the body are kept (a rigid transformation).
    assert np.linalg.norm(arm[0] - arm[3]) == pytest.approx(np.linalg.norm(pts[0] - pts[3]), rel=1e-12)


def test_fixed_translation_when_not_resynced_and_missing_guide_is_reported():
    reg = Registration(resync=False, r_RCS_VCS_m=[1.0, 2.0, 3.0])
    pts = np.zeros((5, 3))
    pts[4] = np.nan
    arm = np.empty((4, 3))
    assert register_arm_kernel(pts, reg.R_RCS_VCS, np.zeros(3), np.eye(3), reg.handle_offset_m, False,
                               reg.r_RCS_VCS_m, arm)
    np.testing.assert_allclose(arm, np.tile([1.0, 2.0, 3.0], (4, 1)))
    assert not register_arm_kernel(pts, Registration().R_RCS_VCS, np.zeros(3), np.eye(3), np.zeros(3), True,
                                   np.zeros(3), arm)


def test_fit_recovers_a_measured_heading_and_translation():
    rng = np.random.default_rng(1)
    yaw = math.radians(163.0)
    R = as_matrix(from_axis_angle([0, 0, 1], yaw))
    r = np.array([1.1, 0.3, -0.4])
    guide = rng.uniform(-0.3, 0.3, size=(300, 3)) + [0.5, 0.2, 0.2]
    handle = guide @ R.T + r + rng.normal(scale=0.005, size=(300, 3))  # 5 mm of suit noise
    reg = fit_registration(guide, handle)
    got = 2 * math.atan2(reg.q_RCS_VCS[3], reg.q_RCS_VCS[0])
    assert abs((got - yaw + math.pi) % (2 * math.pi) - math.pi) < math.radians(1.0)
    np.testing.assert_allclose(reg.r_RCS_VCS_m, r, atol=0.005)
    assert 0.006 < reg.quality["residual_rms_m"] < 0.011  # the noise, sqrt(3) · 5 mm
    with pytest.raises(CalibrationError, match="moved"):
        fit_registration(guide[:1].repeat(10, 0), handle[:1].repeat(10, 0))


def test_artifact_round_trip_and_errors(tmp_path):
    reg = Registration.from_yaw_deg(170.0, handle_offset_m=[0.0, 0.0, 0.1])
    p = tmp_path / "reg.json"
    reg.save(p)
    back = Registration.load(p)
    np.testing.assert_allclose(back.q_RCS_VCS, reg.q_RCS_VCS)
    np.testing.assert_allclose(back.handle_offset_m, [0, 0, 0.1])
    d = json.loads(p.read_text())
    assert d["yaw_deg"] == pytest.approx(170.0) and d["units"]
    d["q_RCS_VCS"] = [1, 1, 0, 0]
    p.write_text(json.dumps(d))
    with pytest.raises(InputError, match="unit quaternion"):
        Registration.load(p)
    p.write_text("{}")
    with pytest.raises(InputError, match="format"):
        Registration.load(p)
