"""Reading motions and their smoothed derivatives."""

import numpy as np
import pytest

from ergocap.errors import InputError
from ergocap.io.opensim_sto import write_mot
from ergocap.io.table import write_table_csv
from ergocap.muscles.motion import read_motion, smooth_derivatives


def test_derivatives_of_a_sine():
    t = np.arange(0, 4, 0.01)
    w = 2 * np.pi * 0.5
    q = np.stack([np.sin(w * t), 0.3 * t**2], axis=1)
    x, v, a = smooth_derivatives(t, q, 6.0)
    inner = slice(50, -50)
    np.testing.assert_allclose(x[inner, 0], np.sin(w * t[inner]), atol=2e-3)
    np.testing.assert_allclose(v[inner, 0], w * np.cos(w * t[inner]), atol=1e-2)
    np.testing.assert_allclose(a[inner, 0], -w * w * np.sin(w * t[inner]), atol=5e-2)
    np.testing.assert_allclose(a[inner, 1], 0.6, atol=1e-2)


def test_gaps_split_the_series():
    t = np.arange(0, 2, 0.01)
    q = np.sin(t)[:, None].copy()
    q[100:103] = np.nan
    q[195:] = np.nan  # a run shorter than 12 frames at the end stays empty
    x, v, a = smooth_derivatives(t, q, None)
    assert np.isnan(x[100:103]).all() and np.isnan(x[195:]).all()
    assert np.isfinite(x[:100]).all() and np.isfinite(a[103:195]).all()
    np.testing.assert_allclose(v[10:90, 0], np.cos(t[10:90]), atol=1e-6)


def test_read_both_formats(tmp_path):
    t = np.arange(5) * 0.01
    write_table_csv(tmp_path / "a.csv", {"time_s": t, "right_elbow_flexion_deg": np.full(5, 90.0)})
    m = read_motion(tmp_path / "a.csv")
    assert m.kind == "ergocap" and m.names == ("right_elbow_flexion",)
    np.testing.assert_allclose(m.q[:, 0], np.pi / 2)
    write_mot(tmp_path / "a.mot", t, {"r_elbow_flex": np.full(5, 45.0)})
    m = read_motion(tmp_path / "a.mot")
    assert m.kind == "opensim" and m.source["in_degrees"]
    np.testing.assert_allclose(m.q[:, 0], np.pi / 4)
    # ergocap kinematics --mot: ergocap's angle names, read as the angles CSV
    write_mot(tmp_path / "b.mot", t, {"right_elbow_flexion": np.full(5, 90.0), "right_shoulder_abduction": np.zeros(5)})
    m = read_motion(tmp_path / "b.mot")
    assert m.kind == "ergocap"
    np.testing.assert_allclose(m.column("right_elbow_flexion"), np.pi / 2)
    with pytest.raises(InputError, match="no such motion"):
        read_motion(tmp_path / "missing.csv")
