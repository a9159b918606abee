"""C3D marker reader: units, labels, lost markers; ezc3d as the oracle on real and written files."""

import ezc3d
import numpy as np
import pytest

from ergocap.io import InputError, read_c3d, read_trial

from .c3d_files import write_c3d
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


def _ezc3d(path):
    """ezc3d's reading, as ergocap's reader used to make it (the oracle)."""
    c = ezc3d.c3d(str(path))
    pts = np.transpose(c["data"]["points"][:3], (2, 1, 0)) * 1e-3
    res = c["data"]["meta_points"]["residuals"][0].T
    lost = (res < 0) | np.all(pts == 0, axis=-1) | ~np.all(np.isfinite(pts), axis=-1)
    pts[lost] = np.nan
    labels = [str(x).strip() for x in c["parameters"]["POINT"]["LABELS"]["value"]]
    return pts, res, labels, float(c["parameters"]["POINT"]["RATE"]["value"][0]), c["header"]["points"]["first_frame"]


def test_all_shared_trials_equal_ezc3d_bit_for_bit(shared_data):
    for f in sorted((shared_data / "upperlimb_imu_optical/trials").glob("*/*.c3d")):
        m = read_c3d(f)
        pts, res, labels, rate, first = _ezc3d(f)
        assert m.rate_hz == rate == 120.0 and list(m.labels) == labels and len(labels) == 35
        np.testing.assert_array_equal(m.positions_m, pts)  # same bits, NaN in the same places
        np.testing.assert_array_equal(m.source["residuals"] < 0, res < 0)
        assert m.source["first_frame"] == first
        assert np.nanmax(np.abs(m.positions_m)) < 5, f


def test_fixture_equals_ezc3d():
    m = read_c3d(C3D)
    pts, res, labels, rate, first = _ezc3d(C3D)
    np.testing.assert_array_equal(m.positions_m, pts)
    assert list(m.labels) == labels and m.rate_hz == rate and m.source["first_frame"] == first


@pytest.mark.parametrize("processor", ["intel", "dec"])
@pytest.mark.parametrize("float_data", [True, False])
@pytest.mark.parametrize("analog", [0, 3])
def test_processors_formats_and_analog_interleave_equal_ezc3d(tmp_path, processor, float_data, analog):
    """Files written from the C3D guide (tests/io/c3d_files.py): DEC F-floats, int16 scaled data,
    analog samples between the frames; ezc3d reads the same positions and lost markers."""
    rng = np.random.default_rng(7)
    xyz = rng.uniform(-1500, 1500, (9, 4, 3)).round(1)
    w4 = rng.integers(0, 60, (9, 4)).astype(float)
    w4[2, 1] = w4[6, 3] = -1  # not seen
    f = write_c3d(tmp_path / "w.c3d", xyz, ["A", "B", "C", "D"], processor=processor, float_data=float_data,
                  residual_word=w4, analog_per_frame=analog, rate_hz=150.0)
    m = read_c3d(f)
    pts, res, labels, rate, _ = _ezc3d(f)
    assert m.rate_hz == rate == 150.0 and m.source["processor"] == processor
    np.testing.assert_allclose(m.positions_m, pts, rtol=1e-6, atol=0)
    np.testing.assert_array_equal(np.isnan(m.positions_m), np.isnan(pts))
    np.testing.assert_array_equal(m.source["residuals"] < 0, res < 0)
    ok = np.isfinite(m.positions_m[..., 0])
    np.testing.assert_allclose(m.positions_m[ok] * 1e3, xyz[ok], atol=0.051 if not float_data else 1e-3)


def test_mips_big_endian_equals_intel(tmp_path):
    """ezc3d does not read MIPS (big-endian) files; the same data written both ways read the same."""
    rng = np.random.default_rng(3)
    xyz = rng.uniform(-900, 900, (5, 2, 3))
    a = read_c3d(write_c3d(tmp_path / "i.c3d", xyz, ["A", "B"], processor="intel"))
    b = read_c3d(write_c3d(tmp_path / "m.c3d", xyz, ["A", "B"], processor="mips"))
    np.testing.assert_array_equal(a.positions_m, b.positions_m)
    assert b.source["processor"] == "mips"


def test_header_and_parameter_damage_is_named_with_its_byte(tmp_path):
    good = C3D.read_bytes()
    cases = {
        "key": (1, b"\x51", r"byte 1 is 0x51, expected 0x50"),
        "block": (0, b"\xff", r"byte 0: parameter section at byte 130048, past the end"),
        "processor": (512 + 3, b"\x10", r"byte 515: processor type 16"),
    }
    for name, (at, val, msg) in cases.items():
        p = tmp_path / f"{name}.c3d"
        p.write_bytes(good[:at] + val + good[at + 1:])
        with pytest.raises(InputError, match=msg):
            read_c3d(p)


def test_truncation_is_refused_or_flagged(tmp_path):
    p = tmp_path / "t.c3d"
    p.write_bytes(C3D.read_bytes()[:40_000])
    with pytest.raises(InputError, match=r"truncated: the header declares 120 frames .* holds 68 complete frames"):
        read_c3d(p)
    m = read_c3d(p, allow_truncated=True)
    assert m.positions_m.shape[0] == 68 and m.source["truncated"] == {"frames_declared": 120, "frames_found": 68}
