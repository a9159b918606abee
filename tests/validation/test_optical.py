"""ISB segment frames from markers, mapped onto the ergocap BCS, on synthetic markers with known truth."""

import numpy as np
import pytest

from ergocap import rotations as rot
from ergocap.io import MarkerRecording
from ergocap.validation.optical import (
    isb_frames,
    neutral_pose_report,
    optical_joint_angles,
    segment_orientations,
)

X, Y, Z = np.eye(3)

#: Right-arm markers in the neutral pose, in VCS coordinates (x anterior, y left, z up,
#: palms facing the thighs, thumbs forward): every BCS is the identity here.
NEUTRAL_RIGHT = {
    "IJ": [0.05, 0.0, 1.45], "C7": [-0.08, 0.0, 1.50], "PX": [0.07, 0.0, 1.25], "T8": [-0.10, 0.0, 1.25],
    "GHJC": [0.0, -0.18, 1.40], "EL": [0.0, -0.21, 1.10], "EM": [0.0, -0.15, 1.10],
    "US": [0.0, -0.18, 0.85], "RS": [0.05, -0.18, 0.85],
    "MCP3": [0.025, -0.18, 0.75], "MCP2": [0.05, -0.18, 0.76], "MCP5": [-0.01, -0.18, 0.76],
}
THORAX = ("IJ", "C7", "PX", "T8")
HUMERUS = ("GHJC", "EL", "EM")
FOREARM = ("US", "RS")
HAND = ("MCP3", "MCP2", "MCP5")


def _apply(q, p, centre):
    return centre + rot.rotate(q, p - centre)


def posed_markers(q_thorax, q_humerus, q_forearm, q_hand, q_lab=None, side="right"):
    """Markers of a chain posed with absolute segment rotations (N, 4) each, then seen in a lab frame."""
    n = q_thorax.shape[0]
    base = {k: np.asarray(v, dtype=float) for k, v in NEUTRAL_RIGHT.items()}
    if side == "left":
        base = {k: v * np.array([1.0, -1.0, 1.0]) for k, v in base.items()}
    pos = {}
    for k in THORAX:
        pos[k] = rot.rotate(q_thorax, np.broadcast_to(base[k], (n, 3)))
    gh = base["GHJC"]
    for k in HUMERUS:
        pos[k] = _apply(q_humerus, np.broadcast_to(base[k], (n, 3)), gh)
    emid0 = 0.5 * (base["EL"] + base["EM"])
    emid = 0.5 * (pos["EL"] + pos["EM"])  # elbow centre, carried by the humerus
    for k in FOREARM:
        pos[k] = emid + rot.rotate(q_forearm, np.broadcast_to(base[k] - emid0, (n, 3)))
    wmid0 = 0.5 * (base["US"] + base["RS"])
    wmid = 0.5 * (pos["US"] + pos["RS"])
    for k in HAND:
        pos[k] = wmid + rot.rotate(q_hand, np.broadcast_to(base[k] - wmid0, (n, 3)))
    if q_lab is not None:
        pos = {k: rot.rotate(q_lab, v) + np.array([1.0, 2.0, 0.1]) for k, v in pos.items()}
    labels = tuple(pos)
    return MarkerRecording(time_s=np.arange(n) / 120.0, labels=labels,
                           positions_m=np.stack([pos[k] for k in labels], axis=1), rate_hz=120.0)


def random_quats(rng, n, max_deg=60.0):
    axis = rng.normal(size=(n, 3))
    return rot.from_axis_angle(axis / np.linalg.norm(axis, axis=1, keepdims=True), np.radians(rng.uniform(0, max_deg, n)))


def ident(n):
    return rot.identity(n)


@pytest.mark.parametrize("side", ["right", "left"])
def test_neutral_pose_gives_identity_for_every_segment(side):
    mk = posed_markers(ident(3), ident(3), ident(3), ident(3), side=side)
    seg = segment_orientations(mk, side)
    for name, q in seg.q_GCS_BCS.items():
        np.testing.assert_allclose(rot.angle(q), 0.0, atol=1e-9, err_msg=name)
    assert max(neutral_pose_report(seg).values()) < 1e-9
    for name, a in optical_joint_angles(seg).items():
        np.testing.assert_allclose(a, 0.0, atol=1e-9, err_msg=name)


def test_isb_axes_in_the_neutral_pose_follow_wu_2005():
    """ISB frames are defined in supination; in the neutral pose forearm/hand X is medial, Z anterior."""
    mk = posed_markers(ident(1), ident(1), ident(1), ident(1))
    f = isb_frames(mk, "right")
    np.testing.assert_allclose(f["chest"][0], np.column_stack([X, Z, -Y]), atol=1e-12)       # X fwd, Y up, Z right
    np.testing.assert_allclose(f["right_upper_arm"][0], np.column_stack([X, Z, -Y]), atol=1e-12)
    # Forearm and hand: X (palmar) faces medially (+y for the right arm), Z (radial) forward.
    np.testing.assert_allclose(f["right_forearm"][0], np.column_stack([Y, Z, X]), atol=1e-12)
    np.testing.assert_allclose(f["right_hand"][0], np.column_stack([Y, Z, X]), atol=1e-12)


@pytest.mark.parametrize("side", ["right", "left"])
def test_random_poses_recover_the_true_segment_orientations(side):
    rng = np.random.default_rng(7)
    n = 50
    qt, qu, qf, qh = (random_quats(rng, n) for _ in range(4))
    q_lab = rot.from_axis_angle(np.array([0.3, -0.2, 0.9]) / np.linalg.norm([0.3, -0.2, 0.9]), np.radians(137.0))
    mk = posed_markers(qt, qu, qf, qh, q_lab=np.broadcast_to(q_lab, (n, 4)), side=side)
    seg = segment_orientations(mk, side)
    truth = {"chest": qt, f"{side}_upper_arm": qu, f"{side}_forearm": qf, f"{side}_hand": qh}
    for name, qtrue in truth.items():
        q_expected = rot.multiply(q_lab, qtrue)
        err = rot.angle(rot.multiply(rot.conjugate(q_expected), seg.q_GCS_BCS[name]))
        assert np.max(err) < 1e-9, name


def test_elbow_flexion_and_pronation_signs():
    n = 4
    theta = np.radians([0.0, 30.0, 60.0, 90.0])
    # Elbow flexion: forearm turns about −y (the ISB Z, to the right) by +θ.
    qf = rot.from_axis_angle(-Y, theta)
    mk = posed_markers(ident(n), ident(n), qf, qf)
    ang = optical_joint_angles(segment_orientations(mk))
    np.testing.assert_allclose(ang["right_elbow_flexion"], theta, atol=1e-9)
    np.testing.assert_allclose(ang["right_elbow_pronation"], 0.0, atol=1e-9)
    np.testing.assert_allclose(ang["right_wrist_flexion"], 0.0, atol=1e-9)
    # Pronation of the right forearm: the thumb (anterior) turns medially, +θ about z.
    qp = rot.from_axis_angle(Z, theta)
    ang = optical_joint_angles(segment_orientations(posed_markers(ident(n), ident(n), qp, qp)))
    np.testing.assert_allclose(ang["right_elbow_pronation"], theta, atol=1e-9)
    np.testing.assert_allclose(ang["right_elbow_flexion"], 0.0, atol=1e-9)


def test_wrist_and_shoulder_signs():
    n = 3
    theta = np.radians([10.0, 40.0, 70.0])
    # Wrist flexion of the right hand in the neutral pose: palm (medial, +y) towards the forearm,
    # i.e. the fingers swing medially: rotation about +x.
    qh = rot.from_axis_angle(X, theta)
    ang = optical_joint_angles(segment_orientations(posed_markers(ident(n), ident(n), ident(n), qh)))
    np.testing.assert_allclose(ang["right_wrist_flexion"], theta, atol=1e-9)
    np.testing.assert_allclose(ang["right_wrist_deviation"], 0.0, atol=1e-9)
    # Ulnar deviation: the fingers swing posteriorly (the ulna is posterior): rotation about +y.
    qh = rot.from_axis_angle(Y, theta)
    ang = optical_joint_angles(segment_orientations(posed_markers(ident(n), ident(n), ident(n), qh)))
    np.testing.assert_allclose(ang["right_wrist_deviation"], theta, atol=1e-9)
    # Shoulder flexion (arm forward) and abduction (arm to the right) of the right arm.
    qu = rot.from_axis_angle(-Y, theta)
    ang = optical_joint_angles(segment_orientations(posed_markers(ident(n), qu, qu, qu)))
    np.testing.assert_allclose(ang["right_shoulder_flexion"], theta, atol=1e-9)
    qu = rot.from_axis_angle(-X, theta)
    ang = optical_joint_angles(segment_orientations(posed_markers(ident(n), qu, qu, qu)))
    np.testing.assert_allclose(ang["right_shoulder_abduction"], theta, atol=1e-9)
    np.testing.assert_allclose(ang["right_shoulder_flexion"], 0.0, atol=1e-9)


def test_missing_marker_gives_nan_only_where_needed():
    mk = posed_markers(ident(5), ident(5), ident(5), ident(5))
    k = mk.labels.index("RS")
    mk.positions_m[2, k] = np.nan
    seg = segment_orientations(mk)
    assert np.all(np.isnan(seg.q_GCS_BCS["right_forearm"][2]))
    assert np.all(np.isnan(seg.q_GCS_BCS["right_hand"][2]))  # the hand uses the styloid midpoint
    assert np.all(np.isfinite(seg.q_GCS_BCS["right_upper_arm"]))
    assert np.all(np.isfinite(seg.q_GCS_BCS["right_forearm"][[0, 1, 3, 4]]))
    ang = optical_joint_angles(seg)
    assert np.isnan(ang["right_elbow_flexion"][2]) and np.isfinite(ang["right_shoulder_flexion"][2])


@pytest.mark.parametrize("joint", ["shoulder", "elbow", "wrist"])
@pytest.mark.parametrize("side", ["right", "left"])
def test_kinematics_joint_angles_match_an_independent_reading_of_the_table(joint, side):
    """ergocap.kinematics.angles.joint_angles against conventions.md written out separately here."""
    from ergocap.kinematics.angles import joint_angles

    rng = np.random.default_rng(11)
    q = random_quats(rng, 200, max_deg=80.0)
    a, b = joint_angles(q, joint, side), _joint_angles_table(q, joint, side)
    assert set(b) <= set(a)
    for dof in b:
        np.testing.assert_allclose(wrap_pi(a[dof] - b[dof]), 0.0, atol=1e-9, err_msg=dof)


def wrap_pi(x):
    return np.pi - np.mod(np.pi - x, 2 * np.pi)


def _joint_angles_table(q_p_c, joint, side):
    """The joint-angle table of ``docs/conventions.md``, written out independently (matrices, scipy-free)."""
    from ergocap.rotations import as_euler, as_matrix, from_matrix

    R = as_matrix(q_p_c)
    if side == "left":
        M = np.diag([1.0, -1.0, 1.0])
        R = M @ R @ M
    isb = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])
    hand = np.array([[0, 1.0, 0], [0, 0, 1], [1, 0, 0]])
    if joint == "shoulder":
        e = as_euler(from_matrix(isb @ R @ isb.T), "ZXY")
        return {"flexion": e[..., 0], "abduction": -e[..., 1], "rotation": e[..., 2]}
    if joint == "elbow":
        e = as_euler(from_matrix(isb @ R @ isb.T), "ZXY")
        return {"flexion": e[..., 0], "pronation": e[..., 2]}
    e = as_euler(from_matrix(hand @ R @ hand.T), "ZYX")
    return {"flexion": e[..., 0], "deviation": e[..., 2]}
