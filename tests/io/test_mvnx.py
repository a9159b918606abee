"""MVNX reader on synthetic documents that follow the published schema (see mvnx_fixture.py)."""

import numpy as np
import pytest

from ergocap.io import InputError, read_mvnx, read_mvnx_segments, read_trial
from ergocap.rotations import normalize

from .helpers import gzip_copy
from .mvnx_fixture import make_mvnx

RNG = np.random.default_rng(11)
SEGMENTS = ["Pelvis", "T8", "RightUpperArm"]
SENSORS = ["Pelvis", "RightUpperArm"]


def _data(n=20):
    return (
        normalize(RNG.normal(size=(n, 3, 4))),
        RNG.normal(size=(n, 3, 3)),
        normalize(RNG.normal(size=(n, 2, 4))),
    )


@pytest.mark.parametrize("namespace", [True, False])
def test_sensors_and_segments(tmp_path, namespace):
    sq, sp, nq = _data()
    f = make_mvnx(tmp_path / "take.mvnx", sq, sp, nq, SEGMENTS, SENSORS, frame_rate=60, namespace=namespace)
    r = read_mvnx(f)
    assert r.sensor_ids == tuple(SENSORS) and r.rate_hz == 60.0 and r.n_samples == 20
    np.testing.assert_allclose(r.quat, nq, atol=1e-8)  # 9 decimals in the file; calibration frames skipped
    np.testing.assert_allclose(r.time_s, np.arange(20) / 60)
    assert r.source["skipped_frames"] == {"identity": 1, "tpose": 1, "tpose-isb": 1}
    assert r.source["ecs"] == "NWU" and r.source["mvnx_version"] == "4"
    seg = read_mvnx_segments(f)
    assert seg.labels == tuple(SEGMENTS)
    np.testing.assert_allclose(seg.quat, sq, atol=1e-8)
    np.testing.assert_allclose(seg.position_m, sp, atol=1e-8)


def test_index_jump_is_a_gap_and_gzip(tmp_path):
    sq, sp, nq = _data(10)
    idx = [0, 1, 2, 3, 6, 7, 8, 9, 10, 11]
    f = gzip_copy(make_mvnx(tmp_path / "t.mvnx", sq, sp, nq, SEGMENTS, SENSORS, indices=idx), tmp_path / "t.mvnx.gz")
    r = read_trial(f)
    assert r.source["format"] == "mvnx" and r.n_samples == 12
    assert np.array_equal(np.flatnonzero(~r.valid[:, 0]), [4, 5])
    np.testing.assert_allclose(r.quat[6:, 1], nq[4:, 1], atol=1e-8)


def test_bad_input(tmp_path):
    sq, sp, nq = _data(3)
    f = make_mvnx(tmp_path / "t.mvnx", sq, sp, nq, SEGMENTS, SENSORS)
    text = f.read_text()
    broken = tmp_path / "broken.mvnx"
    broken.write_text(text.replace("</frames>", "</frame>"))
    with pytest.raises(InputError, match=r"broken.mvnx: line \d+: not well-formed"):
        read_mvnx(broken)
    short = tmp_path / "short.mvnx"
    first = text.index("<sensorOrientation>") + len("<sensorOrientation>")
    short.write_text(text[:first] + "1 0 0 " + text[first:])
    with pytest.raises(InputError, match=r"short.mvnx: frame 4: <sensorOrientation> has 11 numbers, expected 4 per item × 2 = 8"):
        read_mvnx(short)
    nonunit = tmp_path / "nonunit.mvnx"
    nonunit.write_text(text[:first] + "3 0 0 0 " + text[first:].split(" ", 4)[4])
    with pytest.raises(InputError, match=r"nonunit.mvnx: frame 4 \(time 0 ms\): <sensorOrientation> of 'Pelvis': quaternion norm 3"):
        read_mvnx(nonunit)
    nodata = tmp_path / "nodata.mvnx"
    nodata.write_text(text.replace('type="normal"', 'type="npose"'))
    with pytest.raises(InputError, match=r"no <frame type=\"normal\"> data frames"):
        read_mvnx(nodata)
