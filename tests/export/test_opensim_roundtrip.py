"""The round trip: OpenSim's ScaleTool and InverseKinematicsTool on the exported virtual markers
give back ergocap's angles on the model's coordinates.

OpenSim runs in a child process in the export folder (its setups' paths are relative to
it, and it writes ``opensim.log`` where it runs). The walking take is thinned to every
40th frame to keep OpenSim's IK (a few frames per second on a loaded 2-core machine) short.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from ergocap.export import MotionMapping, read_osim, write_opensim_setup

from .conftest import ROOT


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


def _rms(ik, ours, names):
    return {c: float(np.sqrt(np.mean((ik[c] - ours[c]) ** 2))) for c in names}


@pytest.fixture(scope="module")
def walking_thin(walking, rajagopal):
    res = walking["result"]
    t, q = res.time_s[::40], res.q_VCS_BCS[::40]
    mp = MotionMapping.build(read_osim(rajagopal), res.segments)
    return walking["body"], mp, t, q, mp.solve(q, t)


@pytest.mark.parametrize("follow", ["model", "measured"])
def test_walking_markers_through_opensim_ik(walking_thin, tmp_path, follow):
    body, mp, t, q, mot = walking_thin
    setup = write_opensim_setup(tmp_path, "walk", mp, body, q, t, follow=follow, motion=mot)
    assert setup.scaled_model.name == "walk_scaled_Rajagopal_2015.osim"
    _run_opensim(setup)
    _, ik, _ = _read_mot(setup.ik_motion)
    ours = mot.file_columns()
    fitted = mot.summary()["fitted"]
    rms = _rms(ik, ours, fitted)
    _, err, _ = _read_mot(setup.ik_motion.with_name("walk_ik_ik_marker_errors.sto"))
    if follow == "model":
        # Done criterion: <= 2° RMS on every coordinate the model has (measured: <= 0.25°).
        assert max(rms.values()) <= 1.0, rms
        assert np.max(err["marker_error_RMS"]) < 0.002  # metres
    else:
        # ergocap's own segment orientations: where the model has our structure the IK agrees...
        for c in ("pelvis_tilt", "pelvis_list", "pelvis_rotation", "lumbar_extension", "lumbar_bending", "lumbar_rotation"):
            assert rms[c] <= 2.0, (c, rms[c])
        # ...and the 1-DoF knee's missing rotation (11° RMS residual) goes into the hip rotation.
        assert rms["hip_rotation_r"] > 4.0 and rms["knee_angle_r"] <= 5.0


def test_arm26_markers_through_opensim_ik(upper_limb, arm26, tmp_path):
    p, res = upper_limb
    t, q = res.time_s[::25], res.q_VCS_BCS[::25]
    mp = MotionMapping.build(read_osim(arm26), res.segments)
    mot = mp.solve(q, t)
    setup = write_opensim_setup(tmp_path, "drink", mp, p.body, q, t, motion=mot)
    _run_opensim(setup)
    _, ik, _ = _read_mot(setup.ik_motion)
    rms = _rms(ik, mot.file_columns(), ["r_shoulder_elev", "r_elbow_flex"])
    assert max(rms.values()) <= 0.5, rms  # Arm26's thorax is welded to the ground: the markers stand where it stands
