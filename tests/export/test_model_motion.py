"""ergocap's angles as OpenSim model coordinates: signs per coordinate, exactness where the
structure matches, OpenSim's own kinematics as the oracle, and OpenSense's walking result."""

from __future__ import annotations

import sys

import numpy as np
import opensim as osim  # the `peer` extra: CI installs it (.ci/run)
import pytest

from ergocap.errors import UsageError
from ergocap.export import MotionMapping, R_G_VCS, orientations_from_angles, read_osim, write_model_mot
from ergocap.kinematics import joint_angles
from ergocap.rotations import angle, as_matrix, conjugate, from_matrix, from_rotvec, multiply
from ergocap.segments import FULL_SUIT

from .conftest import ROOT

osim.Logger.setLevelString("Error")

#: Rajagopal 2015: coordinate -> (ergocap angle it follows, sign), from the model's axes
#: (hip/shoulder/lumbar Z-X-Y about right, anterior, up; adduction positive = our abduction
#: negative; lumbar_extension = our trunk flexion negative) — the same both sides (the left
#: coordinates are mirrored in the model as ours are).
RAJAGOPAL_SIGNS = {
    "hip_flexion_{s}": ("{side}_hip_flexion", +1), "hip_adduction_{s}": ("{side}_hip_abduction", -1),
    "hip_rotation_{s}": ("{side}_hip_rotation", +1), "knee_angle_{s}": ("{side}_knee_flexion", +1),
    "ankle_angle_{s}": ("{side}_ankle_flexion", +1), "arm_flex_{s}": ("{side}_shoulder_flexion", +1),
    "arm_add_{s}": ("{side}_shoulder_abduction", -1), "arm_rot_{s}": ("{side}_shoulder_rotation", +1),
    "elbow_flex_{s}": ("{side}_elbow_flexion", +1), "pro_sup_{s}": ("{side}_elbow_pronation", +1),
}


def _expected_rajagopal():
    out = {"lumbar_extension": ("trunk_flexion", -1), "lumbar_bending": ("trunk_lateral_bending", +1),
           "lumbar_rotation": ("trunk_rotation", +1)}
    for side, s in (("right", "r"), ("left", "l")):
        for c, (a, sign) in RAJAGOPAL_SIGNS.items():
            out[c.format(s=s)] = (a.format(side=side), sign)
    return out


def test_rajagopal_mapping_table(rajagopal):
    mp = MotionMapping.build(read_osim(rajagopal), FULL_SUIT)
    rows = {r["coordinate"]: r for r in mp.table()}
    for c, (name, sign) in _expected_rajagopal().items():
        r = rows[c]
        assert r["status"] == "fitted" and r["ergocap"] == name, (c, r)
        assert np.sign(r["gain"]) == sign, (c, r["gain"])
    # Same axes: exactly ±1 and no cross-talk; oblique or coupled axes: close to 1, some cross-talk.
    for c in ("hip_flexion_r", "hip_adduction_l", "arm_rot_r", "lumbar_bending"):
        assert abs(rows[c]["gain"]) == pytest.approx(1.0, abs=1e-6) and rows[c]["crosstalk"] < 1e-6
    assert 0.95 < rows["knee_angle_r"]["gain"] < 1.05 and rows["knee_angle_r"]["crosstalk"] > 0.2  # walker knee's coupled rotation
    assert 0.95 < rows["elbow_flex_r"]["gain"] < 1.0  # Holzbaur's oblique elbow axis, 13° from the humerus' z
    assert rows["pro_sup_r"]["npose"] == pytest.approx(90.0) and rows["pro_sup_l"]["npose"] == pytest.approx(90.0)
    assert rows["pelvis_tilt"]["ergocap"] == "pelvis about VCS −y"  # the pelvis in the ground: our VCS axes
    assert rows["wrist_flex_r"]["status"] == "held: locked in the model"
    assert rows["knee_angle_r_beta"]["status"].startswith("held: coupled to knee_angle_r")
    assert rows["pelvis_ty"]["status"].startswith("held: translation")
    assert set(mp.unfollowed()) >= {"right_knee_abduction", "right_knee_rotation", "left_ankle_inversion",
                                    "right_wrist_flexion", "left_wrist_deviation"}
    mp2 = MotionMapping.build(read_osim(rajagopal), FULL_SUIT, unlock=["wrist_flex_r", "wrist_dev_r"])
    rows2 = {r["coordinate"]: r for r in mp2.table()}
    assert rows2["wrist_flex_r"]["ergocap"] == "right_wrist_flexion" and rows2["wrist_dev_r"]["ergocap"] == "right_wrist_deviation"


def _random_pose(n, rng, max_deg=35.0):
    """Random segment orientations for the 17 segments (each a rotation of up to max_deg)."""
    rv = rng.normal(size=(n, len(FULL_SUIT), 3))
    rv *= np.radians(rng.uniform(0, max_deg, size=(n, len(FULL_SUIT), 1))) / np.linalg.norm(rv, axis=-1, keepdims=True)
    return from_rotvec(rv)


def test_coordinates_equal_ergocap_angles_where_the_structure_matches(rajagopal):
    """Hip, lumbar and shoulder are Z-X-Y about the same axes as ours: the coordinates are our angles."""
    q = _random_pose(200, np.random.default_rng(7))
    mp = MotionMapping.build(read_osim(rajagopal), FULL_SUIT, clamp=False)  # exactness, apart from the ranges
    mot = mp.solve(q)
    clamped = MotionMapping.build(read_osim(rajagopal), FULL_SUIT).solve(q)
    lo, hi = mp.model.coordinates["hip_flexion_r"].range
    assert clamped.values["hip_flexion_r"].min() >= lo - 1e-12 and clamped.clamped_frames["hip_flexion_r"] > 0
    k = {s: i for i, s in enumerate(FULL_SUIT)}
    rel = lambda p, c: multiply(conjugate(q[:, k[p]]), q[:, k[c]])  # noqa: E731
    ours = {}
    for side in ("right", "left"):
        for n, v in joint_angles(rel("pelvis", f"{side}_thigh"), "hip", side).items():
            ours[f"{side}_hip_{n}"] = v
        for n, v in joint_angles(rel("chest", f"{side}_upper_arm"), "shoulder", side).items():
            ours[f"{side}_shoulder_{n}"] = v
    for n, v in joint_angles(rel("pelvis", "chest"), "trunk", "").items():
        ours[f"trunk_{n}"] = v
    for c, (name, sign) in _expected_rajagopal().items():
        if name in ours:
            np.testing.assert_allclose(mot.values[c], sign * ours[name], atol=1e-9, err_msg=c)
    for b in ("pelvis", "femur_r", "femur_l", "torso", "humerus_r", "humerus_l"):
        assert np.max(mot.residual_rad[b]) < 1e-9


def test_opensim_puts_the_bodies_where_ergocap_puts_the_segments(walking_motion, walking):
    """Our coordinates, set in OpenSim: the bodies turn as ergocap's segments (exactly where the
    structure matches; elsewhere by the residual the mapping reports)."""
    mp, mot = walking_motion
    res = walking["result"]
    om = osim.Model(str(mp.model.path))
    s = om.initSystem()
    cs = om.getCoordinateSet()
    frames = np.arange(0, res.time_s.size, 97)
    for f in frames:
        for c, v in mot.values.items():
            co = cs.get(c)
            co.setLocked(s, False)
            co.setValue(s, float(v[f]), False)
        om.realizePosition(s)
        for ch in mp.chains:
            X = om.getBodySet().get(ch.child_body).getTransformInGround(s)
            R_osim = np.array([[X.R().get(i, j) for j in range(3)] for i in range(3)])
            k = res.segments.index(ch.child_segment)
            R_ergo = R_G_VCS @ as_matrix(res.q_VCS_BCS[f, k]) @ R_G_VCS.T @ mp.R_G_N[ch.child_body]
            if ch.child_body in ("pelvis", "femur_r", "femur_l", "torso"):
                np.testing.assert_allclose(R_osim, R_ergo, atol=1e-8, err_msg=f"frame {f} {ch.child_body}")
            else:  # the chain's own misfit, seen from the parent's fitted pose: bounded by the upstream ones
                err = float(angle(from_matrix(R_osim.T @ R_ergo)))
                assert err < np.radians(60), (f, ch.child_body, np.degrees(err))
    # Per joint (parent = ergocap's segment) the residual is the reported one.
    r = mot.residual_rad["tibia_r"]
    assert np.isfinite(r).all() and 0.5 < np.degrees(np.sqrt(np.mean(r ** 2))) < 30


def test_walking_mot_loads_in_opensim_and_agrees_with_opensense(walking_motion, walking, walking_dir, tmp_path):
    """Done criterion: hip_flexion ≤ 8°, knee_angle ≤ 5°, ankle_angle ≤ 5° RMS (absolute), both sides."""
    mp, mot = walking_motion
    path = tmp_path / "walking_rajagopal.mot"
    write_model_mot(path, mot)
    table = osim.TimeSeriesTable(str(path))
    assert list(table.getColumnLabels()) == list(mp.model.coordinates)  # the model's names and order
    assert table.getNumRows() == mot.time_s.size
    st = osim.Storage(str(path))
    assert st.isInDegrees()
    om = osim.Model(str(mp.model.path))
    om.initSystem()
    om.getSimbodyEngine().convertDegreesToRadians(st)
    for c in ("knee_angle_r", "hip_adduction_l", "knee_angle_r_beta", "pelvis_ty"):
        col = osim.ArrayDouble()
        st.getDataColumn(c, col)
        got = np.array([col.get(i) for i in range(col.getSize())])
        np.testing.assert_allclose(got, mot.values[c], atol=1e-6, err_msg=c)  # OpenSim reads our units
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from _common import read_mot
    finally:
        sys.path.pop(0)
    _, ref, _ = read_mot(walking_dir / "opensense_reference" / "ik_full.mot")
    ours = mot.file_columns()
    n = min(len(ref["knee_angle_r"]), mot.time_s.size)
    floors = {"hip_flexion": 8.0, "knee_angle": 5.0, "ankle_angle": 5.0}
    for c, lim in floors.items():
        for s in "rl":
            d = ours[f"{c}_{s}"][:n] - ref[f"{c}_{s}"][:n]
            rms = float(np.sqrt(np.mean(d ** 2)))
            assert rms <= lim, f"{c}_{s}: {rms:.2f}° RMS against OpenSense (floor {lim}°)"
            assert rms <= {"hip_flexion": 2.5, "knee_angle": 2.5, "ankle_angle": 2.5}[c]  # measured 1.8 / 2.0 / 2.1


def test_arm26_structure_and_its_cost(upper_limb, arm26):
    p, res = upper_limb
    mp = MotionMapping.build(read_osim(arm26), res.segments)
    rows = {r["coordinate"]: r for r in mp.table()}
    assert rows["r_shoulder_elev"]["ergocap"] == "right_shoulder_flexion" and rows["r_shoulder_elev"]["gain"] > 0.99
    assert rows["r_elbow_flex"]["ergocap"] == "right_elbow_flexion" and rows["r_elbow_flex"]["gain"] > 0.99
    assert set(mp.unfollowed()) == {"right_shoulder_abduction", "right_shoulder_rotation", "right_elbow_pronation"}
    mot = mp.solve(res.q_VCS_BCS[::10], res.time_s[::10])
    summ = mot.summary()
    assert summ["residual"]["base"]["rms_deg"] > 1.0  # a welded thorax cannot follow the trunk IMU
    assert summ["residual"]["r_humerus"]["rms_deg"] > 10.0  # 1-DoF shoulder: the drinking task abducts ~45°
    flex = np.degrees(mot.values["r_elbow_flex"])
    ours = np.degrees(res.angle("right_elbow_flexion")[::10])
    assert np.corrcoef(flex, ours)[0, 1] > 0.9


def test_angle_table_rebuilds_the_joint_rotations(upper_limb):
    """A kinematics CSV holds joint angles: rebuilding the orientations gives the same angles back."""
    p, res = upper_limb
    table = res.angles_table_deg()
    at = orientations_from_angles(table)
    assert at.segments == tuple(res.segments)
    np.testing.assert_allclose(at.q_VCS_BCS[:, 0], np.tile([1.0, 0, 0, 0], (res.time_s.size, 1)))  # the root: neutral
    k = {s: i for i, s in enumerate(at.segments)}
    q = at.q_VCS_BCS
    for joint, parent, child in (("shoulder", "chest", "right_upper_arm"), ("elbow", "right_upper_arm", "right_forearm"),
                                 ("wrist", "right_forearm", "right_hand")):
        back = joint_angles(multiply(conjugate(q[:, k[parent]]), q[:, k[child]]), joint, "right")
        for dof, v in back.items():
            np.testing.assert_allclose(np.degrees(v), table[f"right_{joint}_{dof}_deg"], atol=1e-8)
    assert any("third is taken as 0" in n for n in at.notes)


def test_errors(rajagopal):
    m = read_osim(rajagopal)
    with pytest.raises(UsageError, match="none of the segments"):
        MotionMapping.build(m, ["head"])
    with pytest.raises(UsageError, match="not coordinates"):
        MotionMapping.build(m, FULL_SUIT, unlock=["no_such_coordinate"])
    with pytest.raises(UsageError, match="expected shape"):
        MotionMapping.build(m, FULL_SUIT).solve(np.zeros((3, 2, 4)))
