"""Arm26 over its tutorial motion: ergocap's static optimisation against OpenSim 4.6's StaticOptimization tool.

The peer is OpenSim's own ``AnalyzeTool`` run on the shared setup file (``setup_so.xml``:
activation exponent 2, the model's force set, 6 Hz low-pass); ergocap reads the same
model through the ``opensim`` package and solves each frame itself.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("opensim")  # the optional 'opensim' extra; CI installs it (.ci/run)


@pytest.fixture(scope="module")
def arm26_peer(tmp_path_factory):
    """OpenSim's StaticOptimization run on a writable copy of the shared Arm26 folder (benchmarks/_muscles.py)."""
    from tests.conftest import shared_data_dir

    from ergocap.io.opensim_sto import read_sto

    shared_data_dir()  # skips when ../shared/data is absent
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from _muscles import run_opensim_so

    work, _ = run_opensim_so(tmp_path_factory.mktemp("arm26"))
    return work, read_sto(work / "so_out" / "arm26_StaticOptimization_activation.sto")


@pytest.fixture(scope="module")
def arm26(arm26_peer):
    return arm26_peer[0]


@pytest.fixture(scope="module")
def peer(arm26_peer):
    return arm26_peer[1]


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
