"""Calibration quality that speaks up: warnings when functional axes move a frame far, or disagree."""

import numpy as np
import pytest

from ergocap import rotations as rot
from ergocap.calibration import MAX_FUNCTIONAL_CHANGE_DEG, calibrate, functional_warnings

from .simulate import make_suit, posture, random_quat, recording_from_bcs

X, Y, Z = np.eye(3)
SEGS = ("chest", "right_upper_arm", "right_forearm", "right_hand")


def R(axis, deg):
    return rot.from_axis_angle(axis, np.radians(deg))


@pytest.fixture
def setup():
    rng = np.random.default_rng(3)
    truth = {s: random_quat(rng) for s in SEGS}
    return truth, make_suit(SEGS, truth["chest"], "chest"), R(Z, 20.0)


def _trials(truth, q_ECS_VCS, deviation_axis=Y):
    t = np.arange(800) / 100.0
    swing = np.radians(40) * (1 - np.cos(2 * np.pi * 0.4 * t))

    def trial(seg, axis):
        q = np.stack([posture(SEGS, {seg: rot.from_axis_angle(axis, a)}) for a in swing])
        return recording_from_bcs(q, SEGS, q_ECS_VCS, truth)

    return {"wrist_flexion": trial("right_hand", X), "wrist_deviation": trial("right_hand", deviation_axis)}


def _npose(truth, q_ECS_VCS, held):
    return {"npose": recording_from_bcs(np.repeat(held[None], 120, axis=0), SEGS, q_ECS_VCS, truth)}


def test_a_clean_calibration_raises_no_warning(setup):
    truth, suit, V = setup
    cal = calibrate(suit, _npose(truth, V, posture(SEGS, {})), _trials(truth, V))
    assert cal.warnings == [] and functional_warnings(cal) == []


def test_a_static_pose_far_from_the_assumed_one_is_reported(setup):
    truth, suit, V = setup
    # The hand was held turned 40° about its long axis during the N-pose.
    held = posture(SEGS, {"right_hand": R(Z, 40.0)})
    cal = calibrate(suit, _npose(truth, V, held), _trials(truth, V))
    change = cal.segments["right_hand"].quality["change_deg"]
    assert change == pytest.approx(40.0, abs=0.5) and change > MAX_FUNCTIONAL_CHANGE_DEG
    (w,) = cal.warnings
    assert w.startswith("right_hand:") and "40.0°" in w and "static pose" in w
    d = cal.to_dict()
    assert d["warnings"] == cal.warnings  # recorded in the artifact


def test_two_movements_of_one_joint_that_disagree_are_reported(setup):
    truth, suit, V = setup
    # "Deviation" done 25° into flexion: its axis is 65° from the flexion axis, not 90°.
    mixed = rot.rotate(R(Z, 25.0), Y)
    cal = calibrate(suit, _npose(truth, V, posture(SEGS, {})), _trials(truth, V, deviation_axis=mixed))
    assert any("not perpendicular" in w and "right_hand" in w for w in cal.warnings), cal.warnings
