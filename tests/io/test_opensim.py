"""OpenSim .sto / .mot: the quaternion table reader, writers round trip, bad input."""

import numpy as np
import pytest

from ergocap.io import (
    InputError, Recording, read_mot, read_quaternion_sto, read_sto, write_mot, write_quaternion_sto, write_sto,
)
from ergocap.rotations import normalize

from .helpers import STO, edit_lines

RNG = np.random.default_rng(3)


def test_read_quaternion_table():
    r = read_quaternion_sto(STO)
    assert r.sensor_ids[:2] == ("torso_imu", "pelvis_imu") and len(r.sensor_ids) == 8
    assert r.n_samples == 200 and r.rate_hz == 100.0 and r.valid.all()
    np.testing.assert_allclose(r.time_s[:3], [0, 0.01, 0.02])
    np.testing.assert_allclose(r.quat[0, 0], [0.5105588968224414, 0.4570645371936038, -0.6688411554744984, 0.2882240976375608], rtol=1e-12)
    assert r.source["format"] == "opensim_sto" and "ecs" not in r.source


def test_read_full_quaternion_table(shared_data):
    r = read_quaternion_sto(shared_data / "opensense_walking/walking_orientations.sto")
    assert r.n_samples == 2432 and r.time_s[-1] == pytest.approx(24.31)


def _recording(n=50, s=3, gaps=True):
    q = normalize(RNG.normal(size=(n, s, 4)))
    if gaps:
        q[5:8, 1] = np.nan
    return Recording(time_s=np.arange(n) / 100.0, sensor_ids=("a", "b_imu", "c"), quat=q, rate_hz=100.0)


def test_quaternion_table_round_trip(tmp_path):
    r = _recording()
    f = tmp_path / "q.sto"
    write_quaternion_sto(f, r)
    back = read_quaternion_sto(f)
    assert back.sensor_ids == r.sensor_ids and back.rate_hz == r.rate_hz
    np.testing.assert_array_equal(back.time_s, r.time_s)
    # 17 digits: exact up to the reader's renormalisation (1 ulp); NaN gaps stay gaps
    np.testing.assert_allclose(back.quat, r.quat, rtol=0, atol=1e-15)
    assert "DataType=Quaternion" in f.read_text()


def test_mot_round_trip(tmp_path):
    t = np.arange(30) / 60.0
    cols = {"right_shoulder_flexion": RNG.normal(size=30) * 40, "trunk_flexion": RNG.normal(size=30)}
    cols["trunk_flexion"][3] = np.nan
    f = tmp_path / "angles.mot"
    write_mot(f, t, cols)
    text = f.read_text().splitlines()
    assert "inDegrees=yes" in text and text[text.index("endheader") + 1] == "time\tright_shoulder_flexion\ttrunk_flexion"
    back = read_mot(f)
    assert back.in_degrees is True and list(back.columns) == list(cols)
    np.testing.assert_array_equal(back.time_s, t)
    for k in cols:
        np.testing.assert_array_equal(back.columns[k], cols[k])


def test_sto_round_trip(tmp_path):
    t = np.linspace(0, 1, 11)
    f = tmp_path / "x.sto"
    write_sto(f, t, {"a": t**2}, header={"inDegrees": "no"})
    back = read_sto(f)
    assert back.in_degrees is False and back.header["DataType"] == "double"
    np.testing.assert_array_equal(back.columns["a"], t**2)


def test_read_opensense_mot(shared_data):
    ik = read_mot(shared_data / "opensense_walking/opensense_reference/ik_full.mot")
    assert ik.in_degrees and "hip_flexion_r" in ik.columns and ik.time_s.size == 2432


def test_writer_rejects_bad_columns(tmp_path):
    with pytest.raises(InputError, match="column 'a': expected shape"):
        write_sto(tmp_path / "x.sto", [0, 1], {"a": [1, 2, 3]})
    with pytest.raises(InputError, match="increasing"):
        write_sto(tmp_path / "x.sto", [1, 0], {"a": [1, 2]})
    with pytest.raises(InputError, match="without tabs"):
        write_sto(tmp_path / "x.sto", [0, 1], {"a\tb": [1, 2]})


@pytest.mark.parametrize(
    "edits, match",
    [
        ({5: "nothing"}, r"no 'endheader' line"),
        ({8: "0.01\t1,0,0"}, r"line 8: expected 9 tab-separated fields"),
        ({9: "0.02\t" + "\t".join(["1,0,0"] * 8)}, r"line 9: column 'torso_imu': expected 'w,x,y,z' \(4 numbers\), got '1,0,0'"),
        ({10: "0.03\t" + "\t".join(["2,0,0,0"] * 8)}, r"column 'torso_imu': line 10: quaternion norm 2"),
        ({11: "0.04\t" + "\t".join(["1,0,zero,0"] * 8)}, r"line 11: column 'torso_imu.y': expected a number, got 'zero'"),
        ({12: "0.01\t" + "\t".join(["1,0,0,0"] * 8)}, r"line 12: time 0.01 is not after"),
        ({6: "t\ttorso_imu"}, r"line 6: first column must be 'time'"),
    ],
)
def test_bad_input_names_file_and_line(tmp_path, edits, match):
    f = edit_lines(STO, tmp_path / "w.sto", edits)
    with pytest.raises(InputError, match=match) as e:
        read_quaternion_sto(f)
    assert str(f) in str(e.value)


def test_nan_quaternion_cells_are_gaps(tmp_path):
    f = edit_lines(STO, tmp_path / "w.sto", {9: "0.02\t" + "\t".join(["nan,nan,nan,nan"] + ["1,0,0,0"] * 7)})
    r = read_quaternion_sto(f)
    assert not r.valid[2, 0] and r.valid[2, 1:].all() and r.valid.sum() == 200 * 8 - 1


def test_table_reader_refuses_quaternions():
    with pytest.raises(InputError, match="use read_quaternion_sto"):
        read_sto(STO)
