"""Dynamic pendulum calibration (thesis 1.6): simulated truth within the floors, bad input, CLI."""

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from ergocap.cli.main import app
from ergocap.imu_calibration import ImuCalibration, SensorErrorModel
from ergocap.imu_calibration.dynamic import (
    NOMINAL_MOUNTINGS, THESIS_ACCELEROMETER, THESIS_GYROSCOPE, PendulumTrial, calibrate_pendulum,
    mounting_error_matrix, six_position_guess, simulate_trial,
)
from ergocap.imu_calibration.pendulum import PendulumConfig
from ergocap.imu_calibration.pendulum_identify import identify_pendulum
from ergocap.io.recording import InputError

runner = CliRunner()
CFG = PendulumConfig.from_geometry()
TRUTH = CFG.params(zg_m=0.234)
ACC = SensorErrorModel(**THESIS_ACCELEROMETER, unit="m/s^2", raw_unit="LSB")
GYR = SensorErrorModel(**THESIS_GYROSCOPE, unit="rad/s", raw_unit="LSB")


def test_nominal_mountings_put_each_gyro_axis_on_the_pendulum_axis():
    for i, ax in enumerate("xyz"):
        R = NOMINAL_MOUNTINGS[ax]
        assert np.linalg.det(R) == pytest.approx(1.0)
        assert np.allclose(R @ [1, 0, 0], np.eye(3)[i])
    # Eq. 14: Rx(ξ) Ry(β) Rz(γ)
    a, b, c = 0.1, -0.2, 0.3
    Rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    Ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    Rz = np.array([[math.cos(c), -math.sin(c), 0], [math.sin(c), math.cos(c), 0], [0, 0, 1]])
    assert np.allclose(mounting_error_matrix([a, b, c]), Rx @ Ry @ Rz)


@pytest.fixture(scope="module")
def simulated():
    rng = np.random.default_rng(11)
    errs = {ax: np.radians(rng.uniform(-10, 10, 3)) for ax in "xyz"}
    sims = {ax: simulate_trial(ax, TRUTH, ACC, GYR, errs[ax], CFG.imu_distance_m, duration_s=10.0, rng=rng)
            for ax in "xyz"}
    return sims, errs


def _guess():
    up = np.stack([ACC.raw_from_physical(9.81 * e) for e in np.eye(3)])
    dn = np.stack([ACC.raw_from_physical(-9.81 * e) for e in np.eye(3)])
    return six_position_guess(up, dn)


def test_recovers_simulated_truth_within_floors(simulated):
    sims, errs = simulated
    tr = sims["x"].trial
    ident = identify_pendulum(tr.time_s, tr.angle_rad, CFG)
    res = calibrate_pendulum([s.trial for s in sims.values()], ident.params, CFG.imu_distance_m,
                             accelerometer_guess=_guess())
    for est, true in ((res.accelerometer, ACC), (res.gyroscope, GYR)):
        assert np.all(np.abs(est.scale / true.scale - 1) < 0.005)
        assert np.all(np.abs(est.thetas - true.thetas) < 1e-3)
        assert np.all(np.abs(est.bias - true.bias) < 3 * est.bias_u)
        assert np.all(est.scale_u > 0) and np.all(est.theta_u > 0)
    for ax in "xyz":
        assert np.degrees(np.abs(res.mounting_error_rad[ax] - errs[ax])).max() < 0.1
    assert res.rms_gyr_rad_s < 0.01 and res.rms_acc_m_s2 < 0.05
    cal = res.calibration("imu")
    d = cal.to_dict()
    back = ImuCalibration.from_dict(json.loads(json.dumps(d)))
    assert np.allclose(back.model("imu", "gyroscope").matrix(), res.gyroscope.matrix())


def test_bad_input(simulated):
    sims, _ = simulated
    trials = [s.trial for s in sims.values()]
    with pytest.raises(InputError, match="one trial per mounting axis"):
        calibrate_pendulum(trials[:2], TRUTH, CFG.imu_distance_m)
    t = trials[1]
    acc = t.acc_raw.copy()
    acc[5, 2] = np.nan
    with pytest.raises(InputError, match="sample 5: field 'acc' component z"):
        PendulumTrial("y", t.time_s, acc, t.gyr_raw, where="y.csv")
    gyr = t.gyr_raw.copy()
    gyr[300:310, 1] = 32767
    sat = PendulumTrial("y", t.time_s, t.acc_raw, gyr, angle_rad=t.angle_rad, where="y.csv")
    with pytest.raises(InputError, match="y.csv: sample 300: field 'gyr' component y is clipped"):
        calibrate_pendulum([trials[0], sat, trials[2]], TRUTH, CFG.imu_distance_m)
    still = PendulumTrial("z", t.time_s, np.tile(t.acc_raw[0], (t.time_s.size, 1)),
                          np.tile(t.gyr_raw[0], (t.time_s.size, 1)), release_s=1.0, where="z.csv")
    with pytest.raises(InputError, match="z.csv: the gyroscope axis z barely moves"):
        calibrate_pendulum([trials[0], trials[1], still], TRUTH, CFG.imu_distance_m)
    short = PendulumTrial("z", t.time_s[:120], t.acc_raw[:120], t.gyr_raw[:120], release_s=1.0, where="z.csv")
    with pytest.raises(InputError, match="z.csv: trace too short"):
        calibrate_pendulum([trials[0], trials[1], short], TRUTH, CFG.imu_distance_m)


def test_cli_simulate_and_calibrate(tmp_path):
    files = []
    for ax, seed in (("x", 1), ("y", 2), ("z", 3)):
        f = tmp_path / f"{ax}.csv"
        r = runner.invoke(app, ["pendulum", "simulate", str(f), "--axis", ax, "--duration-s", "8",
                                "--mounting-error-deg", "4,-6,8", "--seed", str(seed)])
        assert r.exit_code == 0, r.output
        files.append(str(f))
    pj = tmp_path / "pend.json"
    pj.write_text(json.dumps({"rho": 0.13, "eta_Nms": 23.8e-6, "zg_m": 0.234}))
    out = tmp_path / "cal.json"
    r = runner.invoke(app, ["calibrate-imu", "pendulum", *files, "--pendulum", str(pj), "-o", str(out)])
    assert r.exit_code == 0, r.output
    cal = ImuCalibration.load(out)
    g = cal.model("imu", "gyroscope")
    assert np.allclose(g.scale, GYR.scale, rtol=5e-3)
    assert cal.sensors["imu"]["gyroscope"].method == "pendulum"
    d = json.loads(out.read_text())["sensors"]["imu"]["accelerometer"]
    assert set(d) >= {"matrix", "bias", "unit"} and d["unit"] == "m/s^2"
