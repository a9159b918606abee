"""Ferraris 6-position + 3-rotation calibration: golden numbers on the shared session, imucal, bad input."""

import json

import numpy as np
import pytest

from ergocap.imu_calibration.error_model import SensorErrorModel
from ergocap.imu_calibration.session import read_sections, read_session_csv
from ergocap.imu_calibration.static import calibrate_static, detect_sections
from ergocap.io.recording import InputError, Recording


@pytest.fixture
def ferraris(shared_data):
    d = shared_data / "imu_calibration_ferraris"
    rec = read_session_csv(d / "example_ferraris_session.csv", rate_hz=102.4)
    sec = read_sections(d / "example_ferraris_session_list.json", rec.n_samples)
    return rec, sec, d


def test_ferraris_golden_numbers(ferraris):
    rec, sec, _ = ferraris
    res = calibrate_static(rec, sec)
    for k, v in res.g_norm_after.items():
        assert abs(v - 9.81) < 0.01, (k, v)
    # imucal's published raw figures for the same windows (data/README.md)
    assert res.rotation_deg_raw["x_rot"] == pytest.approx(-371.9, abs=0.1)
    assert res.rotation_deg_raw["y_rot"] == pytest.approx(-354.8, abs=0.1)
    for k, v in res.rotation_deg_after.items():
        assert abs(abs(v) - 360) < 1, (k, v)
    assert min(res.g_norm_raw.values()) < 9.3 and max(res.g_norm_raw.values()) > 10.4
    acc = res.calibration.model(rec.sensor_ids[0], "accelerometer")
    assert acc.scale_u is not None and np.all(acc.scale_u > 0) and np.all(acc.scale_u < 1e-3)


def test_ferraris_auto_sections_agree(ferraris):
    rec, sec, _ = ferraris
    auto = detect_sections(rec)
    assert set(auto) == set(sec)
    res = calibrate_static(rec, None, n_monte_carlo=0)
    for v in res.g_norm_after.values():
        assert abs(v - 9.81) < 0.01
    ref = calibrate_static(rec, sec, n_monte_carlo=0)
    sid = rec.sensor_ids[0]
    assert np.allclose(res.calibration.model(sid, "accelerometer").matrix(),
                       ref.calibration.model(sid, "accelerometer").matrix(), atol=2e-3)


def test_against_imucal(ferraris):
    imucal = pytest.importorskip("imucal")
    pd = pytest.importorskip("pandas")
    rec, sec, d = ferraris
    data = pd.read_csv(d / "example_ferraris_session.csv", index_col=0)
    sl = pd.read_json(d / "example_ferraris_session_list.json").T
    regions = imucal.ferraris_regions_from_section_list(data, sl)
    info = imucal.FerrarisCalibration().compute(regions, sampling_rate_hz=102.4, from_acc_unit="m/s^2", from_gyr_unit="deg/s")
    ours = calibrate_static(rec, sec, n_monte_carlo=0).calibration
    sid = rec.sensor_ids[0]
    acc_i, gyr_i = info.calibrate(data[["acc_x", "acc_y", "acc_z"]].to_numpy(), data[["gyr_x", "gyr_y", "gyr_z"]].to_numpy(),
                                  "m/s^2", "deg/s")
    acc_o = ours.model(sid, "accelerometer").apply(rec.acc[:, 0])
    gyr_o = np.rad2deg(ours.model(sid, "gyroscope").apply(rec.gyr[:, 0]))
    # Same method for the accelerometer: same bias (Eq. 13) and matrix.
    assert np.max(np.abs(acc_o - acc_i)) < 1e-6
    # imucal also removes the gyroscope's acceleration sensitivity (K_ga), which the
    # thesis's model lacks: the difference is the size of that term, ~0.1 deg/s.
    a, b = sec["z_rot"]
    assert np.sqrt(np.mean((gyr_o[a:b] - gyr_i[a:b]) ** 2)) < 0.5


def _synthetic_session(rate=100.0, noise=0.01, rng=None):
    """Six poses + three full turns of a sensor with known errors."""
    from ergocap.rotations import from_axis_angle, multiply, rotate, conjugate

    rng = rng or np.random.default_rng(3)
    acc_m = SensorErrorModel([1.02, 0.97, 1.01], [0.2, -0.3, 0.1], 0.01, -0.005, 0.008, unit="m/s^2", raw_unit="m/s^2")
    gyr_m = SensorErrorModel(np.array([1.03, 0.98, 1.0]) * 180 / np.pi, [0.5, -0.4, 0.2], 0.004, 0.002, -0.003,
                             unit="rad/s", raw_unit="deg/s")
    g = np.array([0, 0, 9.81])
    ex = np.eye(3)
    still = int(2 * rate)
    # orientations q_E_S for the poses: sensor axis i up (+) or down (-)
    poses = {"x_p": from_axis_angle(ex[1], -np.pi / 2), "x_a": from_axis_angle(ex[1], np.pi / 2),
             "y_p": from_axis_angle(ex[0], np.pi / 2), "y_a": from_axis_angle(ex[0], -np.pi / 2),
             "z_p": np.array([1.0, 0, 0, 0]), "z_a": from_axis_angle(ex[0], np.pi)}
    acc, gyr, sec = [], [], {}
    i = 0
    for k, q in poses.items():
        f = rotate(conjugate(q), g)
        acc.append(np.tile(f, (still, 1)))
        gyr.append(np.zeros((still, 3)))
        sec[k] = (i + 20, i + still - 20)
        i += still
    for ax, pose in zip(range(3), ("x_p", "y_p", "z_p")):
        n = int(4 * rate)
        w = np.zeros((n, 3))
        w[:, ax] = -2 * np.pi / (n / rate) * np.sin(np.linspace(0, np.pi, n)) ** 2 * 2  # integrates to -2π
        q = poses[pose]
        fs = []
        for kk in range(n):
            fs.append(rotate(conjugate(q), g))
            q = multiply(q, from_axis_angle(ex[ax], w[kk, ax] / rate))
        pad = int(rate)
        acc.append(np.vstack([np.tile(fs[0], (pad, 1)), np.array(fs), np.tile(fs[0], (pad, 1))]))
        gyr.append(np.vstack([np.zeros((pad, 3)), w, np.zeros((pad, 3))]))
        sec[f"{'xyz'[ax]}_rot"] = (i + pad - 5, i + pad + n + 5)
        i += n + 2 * pad
    acc, gyr = np.vstack(acc), np.vstack(gyr)
    acc_raw = acc_m.raw_from_physical(acc) + rng.normal(0, noise, acc.shape)
    gyr_raw = gyr_m.raw_from_physical(gyr) + rng.normal(0, noise, gyr.shape)
    n = len(acc)
    rec = Recording(np.arange(n) / rate, ("sim",), np.full((n, 1, 4), np.nan), rate, acc=acc_raw[:, None],
                    gyr=gyr_raw[:, None], source={"acc_unit": "m/s^2", "gyr_unit": "deg/s", "path": "sim"})
    return rec, sec, acc_m, gyr_m


def test_simulated_truth_recovered():
    rec, sec, acc_m, gyr_m = _synthetic_session()
    res = calibrate_static(rec, sec, n_monte_carlo=50)
    a = res.calibration.model("sim", "accelerometer")
    g = res.calibration.model("sim", "gyroscope")
    assert np.allclose(a.matrix(), acc_m.matrix(), atol=2e-4)
    assert np.allclose(a.bias, acc_m.bias, atol=2e-3)
    assert np.allclose(g.matrix(), gyr_m.matrix(), rtol=2e-3, atol=2e-5)
    assert np.allclose(g.bias, gyr_m.bias, atol=5e-3)


def test_bad_input_is_refused(tmp_path, ferraris):
    rec, sec, d = ferraris
    # A window that is not static.
    bad = dict(sec, x_p=sec["x_rot"])
    with pytest.raises(InputError, match="x_p.*not static|gravity is not along"):
        calibrate_static(rec, bad, n_monte_carlo=0)
    # A rotation window that is only a part of the turn.
    a, b = sec["y_rot"]
    with pytest.raises(InputError, match="y_rot.*full turn"):
        calibrate_static(rec, dict(sec, y_rot=(a, (a + b) // 2)), n_monte_carlo=0)
    # Clipped samples inside a window.
    gyr = rec.gyr.copy()
    a, b = sec["z_rot"]
    gyr[a + 50:a + 60, 0, 2] = gyr[:, 0, 2].min() - 1.0
    clipped = Recording(rec.time_s, rec.sensor_ids, rec.quat, rec.rate_hz, acc=rec.acc, gyr=gyr, source=dict(rec.source))
    with pytest.raises(InputError, match="'gyr' component z is clipped"):
        calibrate_static(clipped, sec, n_monte_carlo=0)
    # NaN in the file: the line and field are named.
    lines = (d / "example_ferraris_session.csv").read_text().splitlines()
    parts = lines[100].split(",")
    parts[4] = "nan"
    lines[100] = ",".join(parts)
    p = tmp_path / "nan.csv"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"line 101: field 'acc'"):
        read_session_csv(p, rate_hz=102.4)
    # A section list with a missing section and one past the end.
    s = tmp_path / "s.json"
    s.write_text(json.dumps({k: {"start": v[0], "end": v[1]} for k, v in sec.items() if k != "z_a"}))
    with pytest.raises(InputError, match="z_a"):
        read_sections(s)
    s.write_text(json.dumps({k: {"start": v[0], "end": v[1] + (10**6 if k == "x_p" else 0)} for k, v in sec.items()}))
    with pytest.raises(InputError, match="x_p.*past"):
        read_sections(s, rec.n_samples)
    with pytest.raises(InputError, match="rate"):
        read_session_csv(d / "example_ferraris_session.csv")
