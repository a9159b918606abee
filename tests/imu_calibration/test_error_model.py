"""Error model (thesis Eq. 3-4, 10) and the IMU calibration artifact."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ergocap.imu_calibration import ImuCalibration, InstrumentCalibration, SensorErrorModel, T_inverse, T_matrix
from ergocap.io.recording import InputError, Recording

angles = st.floats(-0.1, 0.1)
scales = st.floats(0.2, 2000.0)
biases = st.floats(-500, 500)


def _model(k, b, th, unit="m/s^2", raw_unit="LSB"):
    return SensorErrorModel(np.array(k), np.array(b), *th, unit=unit, raw_unit=raw_unit)


def test_T_is_inverse_of_eq3():
    th = (0.03, -0.05, 0.01)
    assert np.allclose(T_matrix(*th) @ T_inverse(*th), np.eye(3), atol=1e-15)


def test_thesis_table4_accelerometer_maps_eq12_static_readings():
    # Eq. 12-13: with zero angles the sensor reads k*g + b up and -k*g + b down.
    m = SensorErrorModel([470, 431, 433], [211, 299, 15], unit="m/s^2", raw_unit="LSB")
    g = 9.81
    for i in range(3):
        up = m.bias.copy()
        up[i] += m.scale[i] * g
        assert np.allclose(m.apply(up), g * np.eye(3)[i])


@settings(max_examples=60, deadline=None)
@given(st.tuples(scales, scales, scales), st.tuples(biases, biases, biases), st.tuples(angles, angles, angles))
def test_round_trip_raw_physical(k, b, th):
    m = _model(k, b, th)
    p = np.random.default_rng(0).normal(size=(7, 3)) * 10
    assert np.allclose(m.apply(m.raw_from_physical(p)), p, rtol=1e-9, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.tuples(scales, scales, scales), st.tuples(biases, biases, biases), st.tuples(angles, angles, angles),
       st.tuples(st.floats(-np.pi, np.pi), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)))
def test_from_matrix_recovers_parameters_and_any_rotated_matrix(k, b, th, rv):
    m = _model(k, b, th)
    back = SensorErrorModel.from_matrix(m.matrix(), m.bias)
    assert np.allclose(back.scale, m.scale, rtol=1e-9)
    assert np.allclose(back.thetas, m.thetas, atol=1e-9)
    assert np.allclose(back.rotation, np.eye(3), atol=1e-9)
    from ergocap.rotations import as_matrix, from_axis_angle

    axis = np.array(rv[1:])
    if np.linalg.norm(axis) < 1e-3:
        axis = np.array([0.0, 0, 1])
    R = as_matrix(from_axis_angle(axis / np.linalg.norm(axis), rv[0]))
    M = R @ m.matrix()
    back = SensorErrorModel.from_matrix(M, m.bias)
    assert np.allclose(back.matrix(), M, rtol=1e-9, atol=1e-12 * np.abs(M).max())


def test_from_matrix_refuses_mirror():
    with pytest.raises(ValueError, match="determinant"):
        SensorErrorModel.from_matrix(np.diag([1.0, 1.0, -1.0]), np.zeros(3))


def test_bad_parameters():
    with pytest.raises(ValueError, match="scale"):
        SensorErrorModel([1, 0, 1], [0, 0, 0])
    with pytest.raises(ValueError, match="bias"):
        SensorErrorModel([1, 1, 1], [0, np.nan, 0])


def _cal():
    acc = _model([1.02, 0.98, 1.01], [0.1, -0.2, 0.3], (0.01, -0.02, 0.005), "m/s^2", "m/s^2")
    acc.scale_u = np.array([1e-4, 1e-4, 1e-4])
    gyr = SensorErrorModel(np.full(3, 180 / np.pi), [1.0, -2.0, 0.5], unit="rad/s", raw_unit="deg/s")
    return ImuCalibration({"imu": {"accelerometer": InstrumentCalibration(acc, "ferraris_6_position", {"file": "x.csv"}),
                                   "gyroscope": InstrumentCalibration(gyr, "ferraris_6_position")}})


def test_artifact_json_round_trip(tmp_path):
    cal = _cal()
    p = tmp_path / "cal.json"
    cal.save(p)
    d = json.loads(p.read_text())
    assert d["format"] == "ergocap.imu_calibration" and d["version"] == 1
    a = d["sensors"]["imu"]["accelerometer"]
    assert np.asarray(a["matrix"]).shape == (3, 3) and len(a["bias"]) == 3 and a["unit"] == "m/s^2"
    assert a["parameters"]["scale"]["uncertainty"] == [1e-4] * 3
    back = ImuCalibration.load(p)
    for inst in ("accelerometer", "gyroscope"):
        assert np.array_equal(back.model("imu", inst).matrix(), cal.model("imu", inst).matrix())
        assert np.array_equal(back.model("imu", inst).bias, cal.model("imu", inst).bias)
    # A bare affine map (another tool's output) is accepted too.
    bare = {"format": "ergocap.imu_calibration", "version": 1,
            "sensors": {"s": {"accelerometer": {"matrix": a["matrix"], "bias": a["bias"], "unit": "m/s^2", "raw_unit": "m/s^2"}}}}
    assert np.allclose(ImuCalibration.from_dict(bare).model("s", "accelerometer").matrix(), a["matrix"])


def test_artifact_refuses_bad_files(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text('{"format": "ergocap.body_calibration", "version": 1}')
    with pytest.raises(InputError, match="format"):
        ImuCalibration.load(p)
    p.write_text("{not json")
    with pytest.raises(InputError, match="line 1"):
        ImuCalibration.load(p)


def _rec(acc_unit="m/s^2", gyr_unit="deg/s"):
    n = 5
    return Recording(np.arange(n) / 100.0, ("imu",), np.full((n, 1, 4), np.nan), 100.0,
                     acc=np.tile([0.1, -0.2, 10.3], (n, 1, 1)), gyr=np.ones((n, 1, 3)),
                     source={"acc_unit": acc_unit, "gyr_unit": gyr_unit})


def test_apply_and_unit_refusal():
    cal = _cal()
    out = cal.apply(_rec())
    assert out.source["gyr_unit"] == "rad/s" and out.source["acc_unit"] == "m/s^2"
    assert np.allclose(out.gyr[0, 0], np.deg2rad([0.0, 3.0, 0.5]))
    with pytest.raises(InputError, match="already calibrated"):
        cal.apply(out)
    with pytest.raises(InputError, match="wrong unit"):
        cal.apply(_rec(gyr_unit="rad/s"))
    with pytest.raises(InputError, match="'acc'.*LSB"):
        cal.apply(_rec(acc_unit="LSB"))
