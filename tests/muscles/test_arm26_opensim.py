"""Arm26 over its tutorial motion: ergocap's static optimisation against OpenSim 4.6's StaticOptimization tool.

The peer is OpenSim's own ``AnalyzeTool`` run on the shared setup file (``setup_so.xml``:
activation exponent 2, the model's force set, 6 Hz low-pass); ergocap reads the same
model through the ``opensim`` package and solves each frame itself.
"""

import shutil

import numpy as np
import pytest

pytest.importorskip("opensim")  # the optional 'opensim' extra; CI installs it (.ci/run)


@pytest.fixture(scope="module")
def arm26(tmp_path_factory):
    from tests.conftest import shared_data_dir

    src = shared_data_dir() / "musculoskeletal" / "arm26"
    work = tmp_path_factory.mktemp("arm26")
    for f in ("arm26.osim", "arm26_InverseKinematics.mot", "setup_so.xml"):
        shutil.copy(src / f, work / f)
    return work


@pytest.fixture(scope="module")
def peer(arm26):
    import os

    import opensim

    from ergocap.io.opensim_sto import read_sto

    opensim.Logger.setLevelString("error")
    cwd = os.getcwd()
    try:
        os.chdir(arm26)
        assert opensim.AnalyzeTool("setup_so.xml").run()
    finally:
        os.chdir(cwd)
    return read_sto(arm26 / "so_out" / "arm26_StaticOptimization_activation.sto")


@pytest.fixture(scope="module")
def ours(arm26):
    from ergocap.muscles import load_model, muscle_activity, read_motion

    model = load_model(arm26 / "arm26.osim")
    return model, muscle_activity(model, read_motion(arm26 / "arm26_InverseKinematics.mot"))


def test_activations_agree_with_opensim(peer, ours):
    _, act = ours
    assert act.time_s.size == peer.time_s.size == 121
    np.testing.assert_allclose(act.time_s, peer.time_s, atol=1e-6)
    for i, m in enumerate(act.muscle_names):
        d = act.activation[:, i] - peer.columns[m]
        assert np.max(np.abs(d)) <= 0.05, m
        assert np.sqrt(np.mean(d**2)) <= 0.02, m
    # a real elbow flexion: the flexors work, the peer's and ours alike
    big = {m for m in act.muscle_names if np.max(peer.columns[m]) > 0.1}
    assert {"BIClong"} <= big and big == {m for i, m in enumerate(act.muscle_names) if act.activation[:, i].max() > 0.1}


def test_moments_balance_through_opensims_own_force_application(ours):
    from ergocap.muscles import read_motion
    from ergocap.muscles.motion import smooth_derivatives

    model, act = ours
    mc = model.coordinates(read_motion(model.path.parent / "arm26_InverseKinematics.mot"))
    q, qd, qdd = smooth_derivatives(mc.time_s, mc.q)
    for k in (0, 40, 80, 120):
        tau = model.inverse_dynamics(q[k], qd[k], qdd[k])
        mm = model.muscle_moments(q[k], qd[k], act.activation[k])
        assert np.max(np.abs(mm + act.reserve_Nm[k] - tau)) < 1e-3
        assert np.max(np.abs(act.reserve_Nm[k])) < 1e-3
