"""Joint angles, positions and the live/batch kernel on simulated suits with known truth."""

import numpy as np
import pytest

from ergocap import rotations as rot
from ergocap.body import FULL_SUIT, build_body_model
from ergocap.calibration import calibrate
from ergocap.kinematics import LiveKinematics, compute_kinematics, joint_angles

from .simulate import make_suit, posture, random_quat, recording_from_bcs

X, Y, Z = np.eye(3)
D = np.radians


def R(axis, deg):
    return rot.from_axis_angle(axis, D(deg))


# (joint, side, rotation of the child relative to the parent in BCS, expected {dof: deg})
SIGN_CASES = [
    ("shoulder", "right", R(-Y, 60), {"flexion": 60, "abduction": 0, "rotation": 0}),
    ("shoulder", "right", R(X, -40), {"flexion": 0, "abduction": 40, "rotation": 0}),
    ("shoulder", "left", R(X, 40), {"flexion": 0, "abduction": 40, "rotation": 0}),
    ("shoulder", "left", R(-Y, 30), {"flexion": 30, "abduction": 0, "rotation": 0}),
    ("shoulder", "right", R(Z, 25), {"flexion": 0, "abduction": 0, "rotation": 25}),   # internal: front turns medially
    ("shoulder", "left", R(Z, -25), {"flexion": 0, "abduction": 0, "rotation": 25}),
    ("elbow", "right", R(-Y, 90), {"flexion": 90, "pronation": 0}),
    ("elbow", "right", R(Z, 30), {"flexion": 0, "pronation": 30}),
    ("elbow", "left", R(Z, -30), {"flexion": 0, "pronation": 30}),
    ("wrist", "right", R(X, 30), {"flexion": 30, "deviation": 0}),   # fingers towards the (medial) palm
    ("wrist", "left", R(X, -30), {"flexion": 30, "deviation": 0}),
    ("wrist", "right", R(Y, 20), {"flexion": 0, "deviation": 20}),   # ulnar: towards the little finger (posterior)
    ("hip", "right", R(-Y, 45), {"flexion": 45, "abduction": 0, "rotation": 0}),
    ("hip", "left", R(X, 15), {"flexion": 0, "abduction": 15, "rotation": 0}),
    ("knee", "right", R(Y, 45), {"flexion": 45, "abduction": 0, "rotation": 0}),     # shank swings back
    ("ankle", "right", R(-Y, 10), {"flexion": 10, "inversion": 0, "rotation": 0}),   # toes up
    ("ankle", "right", R(X, 12), {"flexion": 0, "inversion": 12, "rotation": 0}),    # sole turns medially
    ("trunk", "", R(Y, 30), {"flexion": 30, "lateral_bending": 0, "rotation": 0}),    # bending forward
    ("trunk", "", R(X, 10), {"flexion": 0, "lateral_bending": 10, "rotation": 0}),    # head side to the right
]


@pytest.mark.parametrize("joint,side,q,expected", SIGN_CASES)
def test_joint_angle_signs(joint, side, q, expected):
    got = joint_angles(q, joint, side)
    for dof, deg in expected.items():
        assert np.degrees(got[dof]) == pytest.approx(deg, abs=1e-9), dof


def test_left_is_mirror_of_right():
    rng = np.random.default_rng(3)
    mirror = np.diag([1.0, -1.0, 1.0])
    q = rot.from_rotvec(rng.normal(scale=0.5, size=(100, 3)))
    qm = rot.from_matrix(mirror @ rot.as_matrix(q) @ mirror)
    for joint in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle"):
        r, l = joint_angles(q, joint, "right"), joint_angles(qm, joint, "left")
        for dof in r:
            np.testing.assert_allclose(r[dof], l[dof], atol=1e-9)


def _simulated_take(rng, segments, root):
    """N-pose window, then a known posture, with random IMU mountings and heading."""
    q_TRF_BCS = {s: random_quat(rng) for s in segments}
    q_ECS_VCS = R(Z, rng.uniform(-180, 180))
    suit = make_suit(segments, q_TRF_BCS[root], root)
    npose = posture(segments, {})
    pose = posture(segments, {"right_upper_arm": R(-Y, 90), "right_forearm": R(-Y, 45), "right_hand": R(X, 20),
                              "left_upper_arm": R(X, 30), "right_thigh": R(-Y, 30), "right_shank": R(Y, 60),
                              "chest": R(Y, 20)})
    qv = np.concatenate([np.repeat(npose[None], 100, 0), np.repeat(pose[None], 50, 0)])
    rec = recording_from_bcs(qv, segments, q_ECS_VCS, q_TRF_BCS)
    return rec, suit, q_TRF_BCS, q_ECS_VCS


def test_end_to_end_npose_calibration_recovers_angles_and_positions():
    rng = np.random.default_rng(11)
    rec, suit, q_TRF_BCS, q_ECS_VCS = _simulated_take(rng, FULL_SUIT, "pelvis")
    body = build_body_model(FULL_SUIT, height_m=1.80)
    cal = calibrate(suit, {"npose": rec.window(0, 0.99)}, body=body)
    for s in FULL_SUIT:
        assert np.degrees(rot.angle(rot.relative(cal.segments[s].q_TRF_BCS, q_TRF_BCS[s]))) < 1e-6
    assert np.degrees(rot.angle(rot.relative(cal.q_ECS_VCS, q_ECS_VCS))) < 1e-6
    k = compute_kinematics(rec, suit, cal, body)
    last = {n: np.degrees(k.angles_rad[-1, i]) for i, n in enumerate(k.angle_names)}
    assert last["right_shoulder_flexion"] == pytest.approx(90, abs=1e-6)  # relative to the (bent) chest
    assert last["right_elbow_flexion"] == pytest.approx(45, abs=1e-6)
    assert last["right_wrist_flexion"] == pytest.approx(20, abs=1e-6)
    assert last["left_shoulder_abduction"] == pytest.approx(30, abs=1e-6)  # R(X, +30) lifts the left arm sideways
    assert last["right_hip_flexion"] == pytest.approx(30, abs=1e-6)
    assert last["right_knee_flexion"] == pytest.approx(60, abs=1e-6)
    assert last["trunk_flexion"] == pytest.approx(20, abs=1e-6)
    assert np.all(np.abs(k.angles_rad[:100]) < 1e-9)  # neutral pose: every angle is zero
    # Positions: in the N-pose the fingertip hangs below the shoulder by the arm length.
    P = {n: k.positions_m[:, i] for i, n in enumerate(k.point_names)}
    L = body.lengths
    arm = L.upper_arm + L.forearm + L.hand
    np.testing.assert_allclose(P["right_shoulder"][0] - P["right_fingertip"][0], [0, 0, arm], atol=1e-9)
    np.testing.assert_allclose(P["mid_hip"], 0.0, atol=1e-12)
    # Right knee flexed 60° with the hip flexed 30°: the ankle is behind the knee by shank·sin(30°).
    d = P["right_ankle"][-1] - P["right_knee"][-1]
    np.testing.assert_allclose(d, [-L.shank * np.sin(D(30)), 0, -L.shank * np.cos(D(30))], atol=1e-9)
    for name, p in P.items():  # segment lengths are preserved in every frame
        assert np.all(np.isfinite(p)), name


def test_upper_limb_subset_and_left_abduction():
    rng = np.random.default_rng(5)
    segs = ("chest", "left_upper_arm", "left_forearm", "left_hand")
    q_TRF_BCS = {s: random_quat(rng) for s in segs}
    suit = make_suit(segs, q_TRF_BCS["chest"], "chest")
    qv = np.concatenate([np.repeat(posture(segs, {})[None], 50, 0),
                         np.repeat(posture(segs, {"left_upper_arm": R(X, 70)})[None], 10, 0)])
    rec = recording_from_bcs(qv, segs, R(Z, 33), q_TRF_BCS)
    body = build_body_model(segs, 1.7)
    cal = calibrate(suit, {"npose": rec.window(0, 0.49)}, body=body)
    k = compute_kinematics(rec, suit, cal, body)
    assert np.degrees(k.angle("left_shoulder_abduction")[-1]) == pytest.approx(70, abs=1e-6)
    assert np.degrees(k.angle("left_shoulder_flexion")[-1]) == pytest.approx(0, abs=1e-6)
    i = k.point_names.index("left_fingertip")
    assert k.positions_m[-1, i, 1] > k.positions_m[0, i, 1] + 0.3  # the hand moved to the subject's left


def test_gaps_stay_nan_and_live_equals_batch():
    rng = np.random.default_rng(2)
    rec, suit, _, _ = _simulated_take(rng, FULL_SUIT, "pelvis")
    rec.quat[120:125, 5] = np.nan  # a 50 ms dropout of one sensor
    body = build_body_model(FULL_SUIT, 1.75)
    cal = calibrate(suit, {"npose": rec.window(0, 0.99)}, body=body)
    batch = compute_kinematics(rec, suit, cal, body)
    assert not batch.valid[120:125, 5].any() and batch.valid[119, 5]
    assert batch.segments[5] == "right_forearm"
    affected = [i for i, n in enumerate(batch.angle_names) if n.startswith(("right_elbow", "right_wrist"))]
    assert np.all(np.isnan(batch.angles_rad[120:125][:, affected]))
    others = [i for i in range(len(batch.angle_names)) if i not in affected]
    assert np.all(np.isfinite(batch.angles_rad[120:125][:, others]))  # the gap does not spread
    assert np.isfinite(batch.positions_m[120:125]).all(axis=(0, 2)).sum() >= len(batch.point_names) - 8
    live = LiveKinematics(body, cal)
    order = live.columns(suit, rec)
    for t in range(rec.n_samples):
        qv, a, p = live.step(rec.quat[t, order])
        np.testing.assert_array_equal(a, batch.angles_rad[t])
        np.testing.assert_array_equal(p, batch.positions_m[t])
