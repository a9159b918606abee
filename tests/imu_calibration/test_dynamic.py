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
    mounting_error_matrix, simulate_static_session, simulate_trial, static_first_guess,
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


LEAD = {"x": 1.0037, "y": 1.0081, "z": 1.0012}  # releases between samples (100 Hz)


@pytest.fixture(scope="module")
def simulated():
    rng = np.random.default_rng(11)
    errs = {ax: np.radians(rng.uniform(-10, 10, 3)) for ax in "xyz"}
    # A 12-bit encoder with 1 mrad of noise, as in benchmarks/pendulum_sensitivity.py.
    sims = {ax: simulate_trial(ax, TRUTH, ACC, GYR, errs[ax], CFG.imu_distance_m, duration_s=10.0, lead_in_s=LEAD[ax],
                               encoder_noise_rad=1e-3, rng=rng)
            for ax in "xyz"}
    return sims, errs


@pytest.fixture(scope="module")
def static_guess():
    rec, sections = simulate_static_session(ACC, GYR, rng=np.random.default_rng(5))
    return static_first_guess(rec, sections)


def test_static_first_guess_is_the_6_position_calibration(static_guess):
    ga, gg = static_guess
    assert np.allclose(ga.scale, ACC.scale, rtol=1e-3) and np.allclose(ga.bias, ACC.bias, atol=1.0)
    assert np.allclose(ga.thetas, ACC.thetas, atol=1e-3)  # Eq. 12-13 with the full matrix: angles too
    assert np.allclose(gg.scale, GYR.scale, rtol=1e-3) and np.allclose(gg.bias, GYR.bias, atol=0.2)
    assert ga.raw_unit == gg.raw_unit == "LSB"


def test_recovers_simulated_truth_within_floors(simulated, static_guess):
    sims, errs = simulated
    tr = sims["x"].trial
    ident = identify_pendulum(tr.time_s, tr.angle_rad, CFG)
    assert abs(ident.t0_s - LEAD["x"]) < 4 * ident.t0_u_s
    trials = [s.trial for s in sims.values()]
    ga, gg = static_guess
    res = calibrate_pendulum(trials, ident.params, CFG.imu_distance_m, accelerometer_guess=ga, gyroscope_guess=gg,
                             pendulum_cov=ident.covariance)
    for est, true in ((res.accelerometer, ACC), (res.gyroscope, GYR)):
        assert np.all(np.abs(est.scale / true.scale - 1) < 0.005)
        assert np.all(np.abs(est.thetas - true.thetas) < 1e-3)
        assert np.all(np.abs(est.bias - true.bias) < 3 * est.bias_u)
        assert np.all(est.scale_u > 0) and np.all(est.theta_u > 0)
    for ax in "xyz":
        # each release time is fitted on its own encoder trace, within its stated uncertainty
        assert abs(res.release_s[ax] - LEAD[ax]) < 4 * res.release_u_s[ax] and res.release_u_s[ax] < 1e-4
    # The pendulum's covariance adds a reference part to every parameter's uncertainty; the
    # total is the root sum of squares of the two parts of the budget.
    b = res.uncertainty_budget["accelerometer"]
    assert np.all(b["reference"] > 0)
    assert np.allclose(np.hypot(b["noise"], b["reference"])[3:6], res.accelerometer.bias_u)
    exact = calibrate_pendulum(trials, ident.params, CFG.imu_distance_m, accelerometer_guess=ga, gyroscope_guess=gg)
    assert np.all(exact.accelerometer.bias_u <= res.accelerometer.bias_u)
    assert np.allclose(exact.accelerometer.bias, res.accelerometer.bias)
    for ax in "xyz":
        assert np.degrees(np.abs(res.mounting_error_rad[ax] - errs[ax])).max() < 0.1
    assert res.rms_gyr_rad_s < 0.01 and res.rms_acc_m_s2 < 0.05
    cal = res.calibration("imu")
    assert cal.sensors["imu"]["accelerometer"].quality["release_s"]["y"] == res.release_s["y"]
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
    static = tmp_path / "static.csv"
    r = runner.invoke(app, ["pendulum", "simulate-static", str(static), "--seed", "4"])
    assert r.exit_code == 0, r.output
    out = tmp_path / "cal.json"
    r = runner.invoke(app, ["calibrate-imu", "pendulum", *files, "--pendulum", str(pj), "--static", str(static),
                            "--sections", str(tmp_path / "static.sections.json"), "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "calibrate_static" in r.output
    src = json.loads(out.read_text())["sources"][0]
    assert "calibrate_static" in src["first_guess"] and src["pendulum"]["covariance_propagated"] is False
    r = runner.invoke(app, ["calibrate-imu", "pendulum", *files, "--pendulum", str(pj), "--static", str(static),
                            "--initial", str(out), "-o", str(tmp_path / "c2.json")])
    assert r.exit_code == 2 and "not both" in r.output
    cal = ImuCalibration.load(out)
    g = cal.model("imu", "gyroscope")
    assert np.allclose(g.scale, GYR.scale, rtol=5e-3)
    assert cal.sensors["imu"]["gyroscope"].method == "pendulum"
    d = json.loads(out.read_text())["sensors"]["imu"]["accelerometer"]
    assert set(d) >= {"matrix", "bias", "unit"} and d["unit"] == "m/s^2"
