"""C3D marker reader (ezc3d): units, labels, lost markers."""

import ezc3d
import numpy as np
import pytest

from ergocap.io import InputError, read_c3d, read_trial

from .helpers import UPPERLIMB, gzip_copy

C3D = UPPERLIMB / "13.shoulderFlexion_first120.c3d"


def test_fixture_in_metres():
    m = read_c3d(C3D)
    assert m.positions_m.shape == (120, 35, 3) and m.rate_hz == 120.0
    assert m.labels[:3] == ("ST1", "ST2", "ST3") and "GHJC" in m.labels
    assert m.source["units_in_file"] == "mm"
    raw = ezc3d.c3d(str(C3D))["data"]["points"]
    np.testing.assert_allclose(m.positions_m[:, 0], raw[:3, 0].T / 1000)
    assert 0.1 < np.nanmax(np.abs(m.positions_m)) < 3  # a lab, in metres


def _write(path, pts_mm, residuals, labels, units="mm"):
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = labels
    c["parameters"]["POINT"]["UNITS"]["value"] = [units]
    pts = np.ones((4, len(labels), pts_mm.shape[0]))
    pts[:3] = np.transpose(pts_mm, (2, 1, 0))
    c["data"]["points"] = pts
    c["data"]["meta_points"]["residuals"] = residuals.T[None]  # (1, M, N)
    c.write(str(path))
    return path


def test_lost_markers_are_nan(tmp_path):
    n = 10
    pts = np.random.default_rng(1).uniform(100, 900, size=(n, 2, 3))
    pts[3, 0] = 0.0  # all-zero: not seen
    res = np.zeros((n, 2))
    res[5, 1] = -1.0  # negative residual: not seen
    f = _write(tmp_path / "m.c3d", pts, res, ["A", "B"])
    m = read_c3d(f)
    lost = ~np.isfinite(m.positions_m[..., 0])
    assert set(zip(*np.nonzero(lost))) == {(3, 0), (5, 1)}
    np.testing.assert_allclose(m.positions_m[0], pts[0] / 1000, rtol=1e-6)  # C3D stores float32
    assert read_c3d(gzip_copy(f, tmp_path / "m.c3d.gz")).positions_m.shape == (n, 2, 3)


def test_bad_files(tmp_path):
    f = tmp_path / "x.c3d"
    f.write_bytes(b"\x02\x50" + b"\x00" * 100)
    with pytest.raises(InputError, match=r"x.c3d: .*not a C3D file"):
        read_c3d(f)
    with pytest.raises(InputError, match="no such file"):
        read_c3d(tmp_path / "none.c3d")
    with pytest.raises(InputError, match="a C3D marker file, not an IMU recording; use ergocap.io.read_c3d"):
        read_trial(C3D)


def test_all_shared_trials(shared_data):
    for f in sorted((shared_data / "upperlimb_imu_optical/trials").glob("*/*.c3d")):
        m = read_c3d(f)
        assert m.rate_hz == 120.0 and len(m.labels) == 35
        assert np.nanmax(np.abs(m.positions_m)) < 5, f
