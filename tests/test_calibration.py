"""Sensor-to-segment calibration on simulated suits: poses, functional axes, artifact, bad input."""

import json

import numpy as np
import pytest

from ergocap.errors import CalibrationError, UsageError

from ergocap import rotations as rot
from ergocap.body import build_body_model
from ergocap.calibration import BodyCalibration, calibrate, cpose_angle_rad, pose_orientation, refine_functional
from ergocap.io import InputError

from .simulate import make_suit, posture, random_quat, recording_from_bcs

X, Y, Z = np.eye(3)
SEGS = ("chest", "right_upper_arm", "right_forearm", "right_hand")


def R(axis, deg):
    return rot.from_axis_angle(axis, np.radians(deg))


def err_deg(a, b):
    return float(np.degrees(rot.angle(rot.relative(a, b))))


@pytest.fixture
def setup():
    rng = np.random.default_rng(42)
    truth = {s: random_quat(rng) for s in SEGS}
    suit = make_suit(SEGS, truth["chest"], "chest")
    return rng, truth, suit, R(Z, 71.0)


def _hold(segs, q_VCS_BCS, n=120):
    return np.repeat(q_VCS_BCS[None], n, axis=0)


@pytest.mark.parametrize("pose", ["npose", "tpose", "cpose"])
def test_static_pose_recovers_mounting(setup, pose):
    rng, truth, suit, q_ECS_VCS = setup
    body = build_body_model(SEGS, 1.72)
    held = np.stack([pose_orientation(pose, s, body) for s in SEGS])
    noise = rot.from_rotvec(rng.normal(scale=np.radians(0.3), size=(120, len(SEGS), 3)))
    rec = recording_from_bcs(rot.multiply(_hold(SEGS, held), noise), SEGS, q_ECS_VCS, truth)
    cal = calibrate(suit, {pose: rec}, body=body)
    for s in SEGS:
        assert err_deg(cal.segments[s].q_TRF_BCS, truth[s]) < 0.2
        assert 0.1 < cal.segments[s].quality["spread_deg"] < 1.0


def test_cpose_angle_eq8():
    body = build_body_model(SEGS, 1.72)
    L = body.lengths
    theta = cpose_angle_rad(body)
    # The hands meet on the midline: the arm's lateral reach equals half the shoulder width.
    arm = L.upper_arm + L.forearm + 0.5 * L.hand
    assert arm * np.cos(np.pi - theta) == pytest.approx(0.5 * L.shoulder_width)
    q = pose_orientation("cpose", "right_hand", body)
    hand_dir = rot.rotate(q, [0, 0, -1.0])  # the arm's long axis (−z in neutral)
    assert hand_dir[2] == pytest.approx(0, abs=1e-12)  # horizontal
    assert hand_dir[0] > 0 and hand_dir[1] > 0  # forward and towards the midline


def test_mean_static_averages_poses(setup):
    rng, truth, suit, q_ECS_VCS = setup
    body = build_body_model(SEGS, 1.72)
    trials = {}
    for k, pose in enumerate(["tpose", "npose", "cpose"]):
        # Each pose held with a different small error of the arm: the mean lands in between.
        held = np.stack([rot.multiply(pose_orientation(pose, s, body), R(X, (k - 1) * 3.0)) for s in SEGS])
        trials[pose] = recording_from_bcs(_hold(SEGS, held), SEGS, R(Z, 10.0 * k), truth)
    cal = calibrate(suit, trials, body=body)
    for s in SEGS:
        assert err_deg(cal.segments[s].q_TRF_BCS, truth[s]) < 0.05
    assert cal.segments["right_forearm"].method == "mean(tpose,npose,cpose)"
    assert cal.segments["right_forearm"].quality["spread_deg"] > 2.0


def _movement(truth_axis_rot, n=600, amp_deg=50.0, wobble=None):
    t = np.arange(n) / 100.0
    ang = np.radians(amp_deg) * (1 - np.cos(2 * np.pi * 0.5 * t))
    return t, ang


def test_functional_elbow_and_wrist_fix_a_bad_static_pose(setup):
    rng, truth, suit, q_ECS_VCS = setup
    body = build_body_model(SEGS, 1.72)
    # During the N-pose the subject held the forearm pronated 15° and the wrist flexed 10°.
    bad = posture(SEGS, {"right_forearm": R(Z, 15), "right_hand": R(X, 10)})
    static = calibrate(suit, {"npose": recording_from_bcs(_hold(SEGS, bad), SEGS, q_ECS_VCS, truth)}, body=body)
    assert err_deg(static.segments["right_forearm"].q_TRF_BCS, truth["right_forearm"]) > 14
    n = 800
    t = np.arange(n) / 100.0
    swing = np.radians(45) * (1 - np.cos(2 * np.pi * 0.4 * t))
    # The upper arm wobbles during the elbow movements: the relative-motion axis ignores it.
    wobble = rot.from_rotvec(np.stack([0.1 * np.sin(2 * np.pi * 0.3 * t), 0.05 * np.sin(2 * np.pi * 0.7 * t), 0 * t], -1))

    def trial(seg, axis):
        q = np.stack([posture(SEGS, {"right_upper_arm": wobble[i], seg: rot.from_axis_angle(axis, swing[i])}) for i in range(n)])
        return recording_from_bcs(q, SEGS, q_ECS_VCS, truth)

    trials = {
        "elbow_flexion": trial("right_forearm", -Y),
        "elbow_pronation": trial("right_forearm", Z),
        "wrist_flexion": trial("right_hand", X),
        "wrist_deviation": trial("right_hand", Y),
    }
    cal = refine_functional(static, trials, suit, hinge_to_parent=True)
    for s in ("right_forearm", "right_hand"):
        assert err_deg(cal.segments[s].q_TRF_BCS, truth[s]) < 0.1, s
        assert cal.segments[s].quality["elbow_flexion" if "forearm" in s else "wrist_flexion"]["planarity"] > 0.99
    assert cal.segments["right_forearm"].method == "npose+elbow_flexion+elbow_pronation"
    # Provenance: every trial that went in is recorded.
    kinds = [src["kind"] for src in cal.sources]
    assert kinds.count("functional") == 5 and kinds.count("static") == 1  # elbow flexion also sets the humerus y
    assert err_deg(cal.segments["right_upper_arm"].q_TRF_BCS, truth["right_upper_arm"]) < 0.1
    assert cal.segments["right_upper_arm"].method == "npose+elbow_flexion"


def test_functional_without_motion_is_rejected(setup):
    rng, truth, suit, q_ECS_VCS = setup
    still = recording_from_bcs(_hold(SEGS, posture(SEGS, {}), 300), SEGS, q_ECS_VCS, truth)
    static = calibrate(suit, {"npose": still})
    with pytest.raises(CalibrationError, match="too little motion"):
        refine_functional(static, {"elbow_flexion": still}, suit)
    with pytest.raises(UsageError, match="unknown functional movement"):
        refine_functional(static, {"elbow_wave": still}, suit)


def test_missing_sensor_in_calibration_trial_is_named(setup):
    rng, truth, suit, q_ECS_VCS = setup
    rec = recording_from_bcs(_hold(SEGS, posture(SEGS, {})), SEGS, q_ECS_VCS, truth).select(["chest", "right_upper_arm"])
    with pytest.raises(InputError, match="right_forearm"):
        calibrate(suit, {"npose": rec})


def test_artifact_round_trip_and_validation(tmp_path, setup):
    rng, truth, suit, q_ECS_VCS = setup
    rec = recording_from_bcs(_hold(SEGS, posture(SEGS, {})), SEGS, q_ECS_VCS, truth)
    cal = calibrate(suit, {"npose": rec}, body=build_body_model(SEGS, 1.8))
    p = tmp_path / "cal.json"
    cal.save(p)
    back = BodyCalibration.load(p)
    for s in SEGS:
        np.testing.assert_array_equal(back.segments[s].q_TRF_BCS, cal.segments[s].q_TRF_BCS)
    assert back.body["height_m"] == 1.8 and back.sources[0]["pose"] == "npose"
    d = json.loads(p.read_text())
    d["segments"]["chest"]["q_TRF_BCS"] = [2, 0, 0, 0]
    p.write_text(json.dumps(d))
    with pytest.raises(InputError, match=r"segments\.chest\.q_TRF_BCS"):
        BodyCalibration.load(p)
    d["version"] = 99
    p.write_text(json.dumps(d))
    with pytest.raises(InputError, match="version"):
        BodyCalibration.load(p)


def test_heading_from_elbow_flexion_fixes_a_yawed_root_imu(setup):
    """The trunk IMU sits 25° yawed on the body: vcs.heading = elbow_flexion recovers the heading."""
    import dataclasses

    rng, truth, suit, q_ECS_VCS = setup
    wrong_fwd = rot.rotate(truth["chest"], rot.rotate(R(Z, 25), [1.0, 0, 0]))  # 25° off anterior
    suit_bad = dataclasses.replace(suit, vcs_forward_axis=wrong_fwd)
    suit_fix = dataclasses.replace(suit_bad, vcs_heading="elbow_flexion")
    npose = recording_from_bcs(_hold(SEGS, posture(SEGS, {})), SEGS, q_ECS_VCS, truth)
    n = 600
    swing = np.radians(50) * (1 - np.cos(2 * np.pi * 0.4 * np.arange(n) / 100))
    flex = recording_from_bcs(
        np.stack([posture(SEGS, {"right_forearm": rot.from_axis_angle(-Y, a)}) for a in swing]), SEGS, q_ECS_VCS, truth
    )
    bad = calibrate(suit_bad, {"npose": npose})
    assert err_deg(bad.segments["chest"].q_TRF_BCS, truth["chest"]) == pytest.approx(25, abs=0.01)
    fixed = calibrate(suit_fix, {"npose": npose}, {"elbow_flexion": flex})
    for s in SEGS:
        assert err_deg(fixed.segments[s].q_TRF_BCS, truth[s]) < 0.05, s
    assert fixed.vcs["quality"]["heading_correction_deg"] == pytest.approx(-25, abs=0.05)
    with pytest.raises(InputError, match="vcs.heading"):
        calibrate(suit_fix, {"npose": npose})
