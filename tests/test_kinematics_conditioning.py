"""Gimbal-lock spans of the joint decompositions (ergocap.kinematics.conditioning)."""

from __future__ import annotations

import numpy as np
import pytest

from ergocap.kinematics import joint_angles
from ergocap.kinematics.angles import JOINTS, vector_map
from ergocap.kinematics.conditioning import gimbal_lock_notes, near_gimbal_lock
from ergocap.rotations import from_axis_angle, from_euler, multiply


def _shoulder(flex_deg, abd_deg, rot_deg):
    """q_chest_upperarm of a right shoulder with these angles (the decomposition inverted)."""
    jd = JOINTS["shoulder"]
    eul = np.radians(np.stack(np.broadcast_arrays(flex_deg, -np.asarray(abd_deg, float), rot_deg), -1))
    qj = from_euler(jd.sequence, eul)
    return np.concatenate([qj[..., :1], qj[..., 1:] @ vector_map("shoulder", "right")], -1)


def test_the_inverse_used_here_is_the_decomposition():
    a = joint_angles(_shoulder(30.0, 40.0, -20.0), "shoulder", "right")
    assert np.degrees([a["flexion"], a["abduction"], a["rotation"]]) == pytest.approx([30.0, 40.0, -20.0], abs=1e-9)


def test_near_the_lock_a_degree_of_orientation_moves_flexion_by_many():
    """The physical claim behind the margin: the error gain of the outer angles is ~1/cos(middle)."""
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(200, 3))
    dq = from_axis_angle(axes / np.linalg.norm(axes, axis=1, keepdims=True), np.radians(1.0))

    def worst_flexion_change(abd):
        q = _shoulder(40.0, abd, 10.0)
        a0 = joint_angles(q, "shoulder", "right")["flexion"]
        a1 = joint_angles(multiply(q[None], dq), "shoulder", "right")["flexion"]
        return np.degrees(np.max(np.abs(np.angle(np.exp(1j * (a1 - a0))))))

    assert worst_flexion_change(30.0) < 1.5
    assert worst_flexion_change(85.0) > 6.0  # 1/cos(85°) = 11.5 at most


def test_mask_marks_the_middle_angle_within_the_margin_only():
    abd = np.array([0.0, 45.0, 74.0, 76.0, 89.9, -85.0, np.nan])
    a = joint_angles(_shoulder(20.0, np.nan_to_num(abd), 0.0), "shoulder", "right")
    angles = np.stack([a["flexion"], np.where(np.isnan(abd), np.nan, a["abduction"]), a["rotation"]], -1)
    names = ["right_shoulder_flexion", "right_shoulder_abduction", "right_shoulder_rotation"]
    (g,) = near_gimbal_lock(names, angles)
    assert g.joint == "right_shoulder" and g.middle == "right_shoulder_abduction" and g.sequence == "ZXY"
    assert g.outer == ("right_shoulder_flexion", "right_shoulder_rotation")
    assert g.mask.tolist() == [False, False, False, True, True, True, False]


def test_elbow_and_wrist_are_not_checked_and_absent_joints_are_skipped():
    names = ["right_elbow_flexion", "right_elbow_pronation", "right_wrist_flexion", "right_wrist_deviation"]
    assert near_gimbal_lock(names, np.full((3, 4), np.radians(89.0))) == []


def test_notes_say_which_joint_how_long_and_what_is_ill_conditioned():
    t = np.arange(0.0, 10.0, 0.01)
    abd = np.where((t >= 3.0) & (t < 5.0), 85.0, 20.0)
    abd[(t >= 7.0) & (t < 7.5)] = 76.0
    a = joint_angles(_shoulder(10.0, abd, 5.0), "shoulder", "right")
    names = ["right_shoulder_flexion", "right_shoulder_abduction", "right_shoulder_rotation", "left_hip_abduction"]
    angles = np.stack([a["flexion"], a["abduction"], a["rotation"], np.zeros_like(t)], -1)
    (note,) = gimbal_lock_notes(t, names, angles)
    assert note.startswith("right shoulder: abduction within 15° of ±90° for 2.5 s (25 % of the take, 2 spans from 3.0 s)")
    assert "ZXY" in note and "flexion and rotation are ill-conditioned" in note
    assert gimbal_lock_notes(t, names, np.where(np.arange(4) == 1, 0.3, angles)) == []
    with pytest.raises(ValueError, match="margin_deg"):
        near_gimbal_lock(names, angles, margin_deg=0.0)


def _elevation_oracle_deg(q_chest_upperarm):
    """The angle between the humerus's long axis and the chest's, from the rotation itself."""
    from ergocap.rotations import rotate

    up = np.array([0.0, 0.0, 1.0])  # BCS z: proximal along the segment, up in the neutral pose
    v = rotate(q_chest_upperarm, np.broadcast_to(up, q_chest_upperarm.shape[:-1] + (3,)))
    return np.degrees(np.arccos(np.clip(v @ up, -1.0, 1.0)))


def _noisy_lateral_raise(abd_deg, noise_deg, n=400, seed=5):
    rng = np.random.default_rng(seed)
    q = _shoulder(np.full(n, 10.0), np.full(n, abd_deg), np.full(n, 20.0))
    axes = rng.normal(size=(n, 3))
    dq = from_axis_angle(axes / np.linalg.norm(axes, axis=1, keepdims=True), np.radians(rng.normal(0, noise_deg, n)))
    q = multiply(q, dq)
    a = joint_angles(q, "shoulder", "right")
    names = ["right_shoulder_flexion", "right_shoulder_abduction", "right_shoulder_rotation"]
    return q, names, np.stack([a["flexion"], a["abduction"], a["rotation"]], -1)


def test_scoring_angles_read_the_elevation_near_the_lock_and_pass_the_rest_through():
    from ergocap.kinematics.conditioning import ScoringAngles

    q, names, ang = _noisy_lateral_raise(86.0, 1.5)
    raw_flex = np.degrees(ang[:, 0])
    # The decomposition's flexion of an arm held still at 86° abduction swings widely with 1.5° of noise...
    assert np.ptp(raw_flex) > 40.0
    sc = ScoringAngles(names)(ang)
    near = np.abs(np.degrees(ang[:, 1])) > 75.0
    assert near.all()
    # ...the scorers' reading is the humerus's elevation, equal to the geometric oracle, and steady.
    np.testing.assert_allclose(np.degrees(sc[:, 0]), _elevation_oracle_deg(q), atol=1e-9)
    assert np.ptp(np.degrees(sc[:, 0])) < 8.0
    np.testing.assert_array_equal(sc[:, 1:], ang[:, 1:])
    # Away from the lock the angles are passed through, the same object (no copy on the live path).
    _, _, far = _noisy_lateral_raise(40.0, 1.5)
    assert ScoringAngles(names)(far) is far
    # NaN (a gap) stays a gap.
    gap = ang.copy()
    gap[:5, 0] = np.nan
    assert np.isnan(ScoringAngles(names)(gap)[:5, 0]).all()


def test_scores_of_an_arm_held_at_the_side_do_not_follow_the_decomposition_noise():
    """RULA's upper-arm score and OCRA's shoulder-extension zone, on the noisy held lateral raise."""
    from ergocap.ergonomics.ocra import PostureConfig, PostureExposure
    from ergocap.ergonomics.ocra_tables import get_tables
    from ergocap.ergonomics.rula import RulaConfig, rula_scores
    from ergocap.kinematics.conditioning import ScoringAngles

    _, names, ang = _noisy_lateral_raise(88.0, 2.0, n=600, seed=11)
    raw = rula_scores(ang, names, RulaConfig(side="right"))
    sc = rula_scores(ScoringAngles(names)(ang), names, RulaConfig(side="right"))
    assert len(np.unique(raw.upper_arm)) > 1  # the raw flexion lands in several RULA bins
    # Elevation ~88° ± noise: the 45-90° bin (3) or > 90° (4), +1 abducted; never extension or neutral.
    assert set(np.unique(sc.upper_arm).tolist()) <= {4, 5}

    def extension_share(a):
        pe = PostureExposure(PostureConfig("right", names, get_tables()))
        pe.update(a)
        return pe.result({}).shares["shoulder"]["extension_ge_20_deg"]

    assert extension_share(ang) > 0.0
    assert extension_share(ScoringAngles(names)(ang)) == 0.0
