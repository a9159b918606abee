"""The round trip: OpenSim's ScaleTool and InverseKinematicsTool on the exported virtual markers
give back ergocap's angles on the model's coordinates (issue 16: ≤ 2° RMS on every coordinate
the model has).

OpenSim runs in a child process in the export folder (its setups' paths are relative to
it, and it writes ``opensim.log`` where it runs). The takes are thinned (walking every 40th
frame, drinking every 20th on Arm26 and every 100th on Rajagopal, whose IK is the slowest)
to keep OpenSim's IK short on a loaded 2-core machine. The takes and models are in
``../shared/data`` (the fixtures skip without it).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from ergocap.export import MotionMapping, read_osim, write_opensim_setup
from ergocap.export.opensim_setup import IK_WEIGHT_RATIO, ik_clusters, ik_weights, joint_orientations
from ergocap.rotations import angle, relative

from .conftest import ROOT

FLOOR_DEG = 2.0  # issue 16's done-when


def _run_opensim(setup) -> None:
    code = ("import opensim as o; o.Logger.setLevelString('Error'); "
            f"o.ScaleTool({setup.scale_setup.name!r}).run(); o.InverseKinematicsTool({setup.ik_setup.name!r}).run()")
    r = subprocess.run([sys.executable, "-c", code], cwd=setup.ik_setup.parent, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0 and setup.ik_motion.exists(), r.stderr[-2000:]


def _read_mot(path):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from _common import read_mot
    finally:
        sys.path.pop(0)
    return read_mot(path)


def _round_trip(tmp_path, stem, mp, body, q, t, mot, follow):
    """OpenSim's IK on the markers: RMS (deg) per fitted coordinate against our .mot, marker errors (m)."""
    setup = write_opensim_setup(tmp_path, stem, mp, body, q, t, follow=follow, motion=mot)
    _run_opensim(setup)
    _, ik, _ = _read_mot(setup.ik_motion)
    ours = mot.file_columns()
    rms = {c: float(np.sqrt(np.mean((ik[c] - ours[c]) ** 2))) for c in mot.summary()["fitted"]}
    _, err, _ = _read_mot(setup.ik_motion.with_name(f"{stem}_ik_ik_marker_errors.sto"))
    return setup, rms, err["marker_error_RMS"]


@pytest.fixture(scope="module")
def walking_thin(walking, rajagopal):
    res = walking["result"]
    t, q = res.time_s[::40], res.q_VCS_BCS[::40]
    mp = MotionMapping.build(read_osim(rajagopal), res.segments)
    return walking["body"], mp, t, q, mp.solve(q, t)


def test_walking_markers_on_the_model_through_opensim_ik(walking_thin, tmp_path):
    body, mp, t, q, mot = walking_thin
    setup, rms, err = _round_trip(tmp_path, "walk", mp, body, q, t, mot, "model")
    assert setup.scaled_model.name == "walk_scaled_Rajagopal_2015.osim"
    assert max(rms.values()) <= 1.0, rms  # measured: <= 0.2°
    assert np.max(err) < 0.002  # metres: the markers are where the model can put them


def test_walking_joint_markers_meet_the_floor(walking_thin, tmp_path):
    """Markers carrying ergocap's measured joint rotations (all three DoF): OpenSim's IK returns
    every coordinate within the floor, while the tibiae carry what the 1-DoF knee cannot make."""
    body, mp, t, q, mot = walking_thin
    _, rms, err = _round_trip(tmp_path, "walk", mp, body, q, t, mot, "joints")
    assert max(rms.values()) <= FLOOR_DEG, rms  # measured: <= 0.71° (ankles), hips <= 0.14°
    res = mot.summary()["residual"]
    assert res["tibia_r"]["rms_deg"] > 8 and res["tibia_l"]["rms_deg"] > 8  # the knee's abduction + rotation (11° RMS)
    assert np.sqrt(np.mean(err ** 2)) > 0.005  # ...which stays in the markers as their misfit (14 mm RMS)


@pytest.fixture(scope="module")
def drinking(upper_limb):
    p, res = upper_limb
    return p.body, res


def test_drinking_on_arm26(drinking, arm26, tmp_path):
    body, res = drinking
    t, q = res.time_s[::20], res.q_VCS_BCS[::20]
    mp = MotionMapping.build(read_osim(arm26), res.segments)
    mot = mp.solve(q, t)
    _, on_model, _ = _round_trip(tmp_path / "model", "drink", mp, body, q, t, mot, "model")
    assert max(on_model.values()) <= 0.5, on_model  # the thorax is welded to the ground: markers stand where it stands
    _, joints, _ = _round_trip(tmp_path / "joints", "drink", mp, body, q, t, mot, "joints")
    assert max(joints.values()) <= FLOOR_DEG, joints  # measured: 0.96°, with a 33° RMS shoulder residual (1-DoF)
    # ergocap's segment orientations as measured: the forearm's markers also carry the 1-DoF
    # shoulder's misfit, so the elbow's IK angle is not ergocap's elbow angle (measured: 5.3°).
    _, measured, _ = _round_trip(tmp_path / "measured", "drink", mp, body, q, t, mot, "measured")
    assert measured["r_shoulder_elev"] <= FLOOR_DEG and measured["r_elbow_flex"] > 3.0, measured


def test_drinking_joint_markers_on_rajagopal(drinking, rajagopal, tmp_path):
    """The upper-limb suit on Rajagopal: shoulder (3 DoF), 1-DoF elbow, pronation clamped at the
    model's neutral, wrist locked (the hand carries no IK marker)."""
    body, res = drinking
    t, q = res.time_s[::100], res.q_VCS_BCS[::100]
    mp = MotionMapping.build(read_osim(rajagopal), res.segments)
    mot = mp.solve(q, t)
    setup, rms, _ = _round_trip(tmp_path, "drink", mp, body, q, t, mot, "joints")
    assert not any(n.startswith("right_hand") for n in setup.markers.names)
    assert max(rms.values()) <= FLOOR_DEG, rms


def test_joint_orientations_keep_every_measured_joint_rotation(drinking, rajagopal):
    """The ``joints`` markers' segments: each one's rotation from its parent *as the model's
    coordinates place it* is ergocap's measured joint rotation (all three DoF)."""
    body, res = drinking
    t, q = res.time_s[::50], res.q_VCS_BCS[::50]
    mp = MotionMapping.build(read_osim(rajagopal), res.segments)
    mot = mp.solve(q, t)
    qj = joint_orientations(mp, body, q, mot)
    segs = list(res.segments)
    on_model = mot.segment_orientations()
    for s in segs:
        p = body.parents[s]
        if p is None:
            np.testing.assert_allclose(angle(relative(qj[:, 0], q[:, 0])), 0.0, atol=1e-12)
            continue
        i, j = segs.index(s), segs.index(p)
        np.testing.assert_allclose(angle(relative(relative(on_model[:, j], qj[:, i]), relative(q[:, j], q[:, i]))), 0.0,
                                   atol=1e-9)
    # Where the model's joint has ergocap's three DoF (Rajagopal's shoulder) the segment is ergocap's own.
    k = segs.index("right_upper_arm")
    np.testing.assert_allclose(angle(relative(qj[:, k], q[:, k])), 0.0, atol=1e-6)
    # Clusters: two markers on the long axis where the chain has no axial DoF (elbow flexion and
    # pronation: the forearm's twist is pro_sup, so six), none on the hand (the wrist is locked).
    names = [d.name for d in ik_clusters(mp, body)]
    assert sum(n.startswith("right_forearm") for n in names) == 6 and not any(n.startswith("right_hand") for n in names)
    w = ik_weights(body, {n: n.rsplit("_", 1)[0] for n in names})
    assert w["chest_xp"] == IK_WEIGHT_RATIO * w["right_upper_arm_xp"] == IK_WEIGHT_RATIO ** 2 * w["right_forearm_zp"] == IK_WEIGHT_RATIO ** 2
