"""CLI: calibrate-imu static / magnetometer, apply-imu-calibration, fuse."""

import json

import numpy as np
from typer.testing import CliRunner

from ergocap.cli.main import app

runner = CliRunner()


def test_static_apply_fuse(tmp_path, shared_data):
    d = shared_data / "imu_calibration_ferraris"
    cal = tmp_path / "cal.json"
    r = runner.invoke(app, ["calibrate-imu", "static", str(d / "example_ferraris_session.csv"), "--sections",
                            str(d / "example_ferraris_session_list.json"), "--rate-hz", "102.4", "-o", str(cal)])
    assert r.exit_code == 0, r.output
    art = json.loads(cal.read_text())
    sid = next(iter(art["sensors"]))
    assert art["sensors"][sid]["gyroscope"]["unit"] == "rad/s"
    assert art["sensors"][sid]["gyroscope"]["raw_unit"] == "deg/s"
    out = tmp_path / "calibrated.csv"
    r = runner.invoke(app, ["apply-imu-calibration", str(d / "example_ferraris_session.csv"), "--imu-calibration", str(cal),
                            "--rate-hz", "102.4", "-o", str(out)])
    assert r.exit_code == 0, r.output
    data = np.genfromtxt(out, delimiter=",", names=True)
    a, b = 540, 1271
    g = np.linalg.norm(np.column_stack([data["acc_x"], data["acc_y"], data["acc_z"]])[a:b].mean(0))
    assert abs(g - 9.81) < 0.01
    # Wrong unit: the same raw file declared in rad/s is refused, naming the field.
    r = runner.invoke(app, ["apply-imu-calibration", str(d / "example_ferraris_session.csv"), "--imu-calibration", str(cal),
                            "--rate-hz", "102.4", "--gyr-unit", "rad/s", "-o", str(tmp_path / "x.csv")])
    assert r.exit_code == 2 and "wrong unit" in r.output
    # Fusion of the calibrated session (6D, no magnetometer).
    q = tmp_path / "q.csv"
    r = runner.invoke(app, ["fuse", str(d / "example_ferraris_session.csv"), "--imu-calibration", str(cal), "--rate-hz", "102.4",
                            "--gyr-unit", "deg/s", "--mode", "6d", "-o", str(q)])
    assert r.exit_code == 0, r.output
    assert q.read_text().splitlines()[0] == "time_s,qw,qx,qy,qz"


def test_fuse_and_magnetometer_on_broad(tmp_path, shared_data):
    trial = shared_data / "broad" / "02_undisturbed_slow_rotation_B.hdf5"
    q = tmp_path / "q.csv"
    fl = tmp_path / "flags.csv"
    r = runner.invoke(app, ["fuse", str(trial), "-o", str(q), "--flags", str(fl)])
    assert r.exit_code == 0, r.output
    out = np.loadtxt(q, delimiter=",", skiprows=1)
    from ergocap.fusion import broad_errors, read_broad

    rec = read_broad(trial)
    assert out.shape == (rec.n_samples, 5)
    assert broad_errors(out[:, 1:], rec.source["opt_quat"], rec.source["movement"]).total_deg < 1.5
    mc = tmp_path / "mag.json"
    r = runner.invoke(app, ["calibrate-imu", "magnetometer", str(trial), "-o", str(mc)])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["fuse", str(trial), "-o", str(q), "--imu-calibration", str(mc), "--offline"])
    assert r.exit_code == 0, r.output


def test_cli_errors(tmp_path):
    r = runner.invoke(app, ["fuse", str(tmp_path / "missing.hdf5"), "-o", str(tmp_path / "q.csv")])
    assert r.exit_code == 2 and "no such file" in r.output
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    p = tmp_path / "s.csv"
    p.write_text("time_s,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z\n0,0,0,9.81,0,0,0\n")
    r = runner.invoke(app, ["apply-imu-calibration", str(p), "--imu-calibration", str(bad), "-o", str(tmp_path / "o.csv")])
    assert r.exit_code == 2 and "format" in r.output
    r = runner.invoke(app, ["fuse", str(p), "--mode", "7d", "-o", str(tmp_path / "q.csv")])
    assert r.exit_code == 2 and "6d or 9d" in r.output
