"""Units of raw IMU data in ``ergocap fuse``: declared units are converted, implausible ones
named (the gyroscope checked against the turning of gravity in the accelerometer), options
that do not apply warn; VQF's magnetic flag before its first reference is reported as such."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from ergocap.cli.main import app
from ergocap.imu_calibration.units import check_units, gyroscope_scale, to_si
from ergocap.io.recording import Recording
from ergocap.live.sources.sim import SimSuit

runner = CliRunner()


def _sim_csv(tmp_path, gyr_factor: float, name: str, acc_factor: float = 1.0, seconds: float = 20.0):
    """One simulated IMU (the right forearm of the simulated suit: physically consistent acc and gyr)."""
    sim = SimSuit.build(100.0, 7, noise=0.01)
    j = sim.sensors.index("right_forearm")
    n = int(seconds * 100)
    t = np.arange(n) / 100.0
    acc, gyr = sim.acc[:n, j] * acc_factor, sim.gyr[:n, j] * gyr_factor
    p = tmp_path / name
    np.savetxt(p, np.column_stack([t, acc, gyr]), delimiter=",", header="time_s,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z",
               comments="", fmt="%.9g")
    return p


def test_the_gyroscope_scale_is_read_from_gravity():
    sim = SimSuit.build(100.0, 7, noise=0.01)
    j = sim.sensors.index("right_forearm")
    s, support = gyroscope_scale(sim.acc[:, j], sim.gyr[:, j], 100.0)
    assert s == pytest.approx(1.0, abs=0.05) and support > 1.0
    s2, _ = gyroscope_scale(sim.acc[:, j], np.degrees(sim.gyr[:, j]), 100.0)
    assert s2 == pytest.approx(np.pi / 180, rel=0.05)
    # a pure turn about gravity tells nothing
    n = 2000
    w = np.zeros((n, 3))
    w[:, 2] = 1.0
    assert gyroscope_scale(np.tile([0.0, 0.0, 9.81], (n, 1)), w, 100.0)[0] is None


def test_fuse_names_a_deg_s_gyroscope_read_as_rad_s_and_converts_a_declared_one(tmp_path):
    deg = _sim_csv(tmp_path, 180 / np.pi, "deg.csv")
    rad = _sim_csv(tmp_path, 1.0, "rad.csv")
    r = runner.invoke(app, ["fuse", str(deg), "--mode", "6d", "-o", str(tmp_path / "q.csv")])
    assert r.exit_code == 2 and "deg.csv" in r.output and "looks like deg/s" in r.output
    assert "--gyr-unit deg/s" in r.output and "Traceback" not in r.output
    r = runner.invoke(app, ["fuse", str(deg), "--mode", "6d", "--gyr-unit", "deg/s", "-o", str(tmp_path / "q.csv"),
                            "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["units_converted"] == ["gyr converted from deg/s to rad/s (x 0.0174533)"]
    assert d["unit_checks"]["deg"]["gyr_scale"] == pytest.approx(1.0, abs=0.05)
    r2 = runner.invoke(app, ["fuse", str(rad), "--mode", "6d", "-o", str(tmp_path / "q_rad.csv")])
    assert r2.exit_code == 0, r2.output
    a = np.loadtxt(tmp_path / "q.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(tmp_path / "q_rad.csv", delimiter=",", skiprows=1)
    assert np.abs(np.abs(np.sum(a[:, 1:] * b[:, 1:], axis=1)) - 1).max() < 1e-6  # the same orientations
    # rad/s declared as deg/s: converted twice, named too
    r = runner.invoke(app, ["fuse", str(rad), "--mode", "6d", "--gyr-unit", "deg/s", "-o", str(tmp_path / "x.csv")])
    assert r.exit_code == 2 and "declare --gyr-unit rad/s" in r.output


def test_an_accelerometer_in_g_is_named_and_converted(tmp_path):
    g = _sim_csv(tmp_path, 1.0, "g.csv", acc_factor=1 / 9.80665)
    r = runner.invoke(app, ["fuse", str(g), "--mode", "6d", "-o", str(tmp_path / "q.csv")])
    assert r.exit_code == 2 and "looks like g" in r.output
    r = runner.invoke(app, ["fuse", str(g), "--mode", "6d", "--acc-unit", "g", "-o", str(tmp_path / "q.csv")])
    assert r.exit_code == 0, r.output


def test_counts_need_a_calibration():
    rec = Recording(np.arange(10) / 10.0, ("s",), np.full((10, 1, 4), np.nan), 10.0, acc=np.ones((10, 1, 3)),
                    gyr=np.zeros((10, 1, 3)), source={"acc_unit": "LSB", "gyr_unit": "rad/s", "path": "x.csv"})
    with pytest.raises(ValueError, match="no fixed factor.*IMU calibration"):
        to_si(rec)
    rec.source["acc_unit"] = "m/s^2"
    rec.acc[:] = 2048.0
    with pytest.raises(ValueError, match="counts"):
        check_units(rec)


def test_options_that_do_not_apply_to_hdf5_warn_and_the_magnetic_reference(shared_data, tmp_path):
    f = shared_data / "broad" / "02_undisturbed_slow_rotation_B.hdf5"
    r = runner.invoke(app, ["fuse", str(f), "--mode", "9d", "--gyr-unit", "deg/s", "-o", str(tmp_path / "q.csv"),
                            "--flags", str(tmp_path / "flags.csv"), "--json"])
    assert r.exit_code == 0, r.output
    assert "--gyr-unit ignored" in r.stderr
    d = json.loads(r.stdout)
    # VQF's flag is its initial "no reference yet" for the 45 s of rest at the start (26 % of the take) …
    assert d["magnetic"]["vqf_flag_fraction"] == pytest.approx(0.256, abs=0.005)
    assert d["magnetic"]["reference_acquired_s"] == pytest.approx(47.75, abs=0.1)
    # … and after the reference the undisturbed trial is undisturbed.
    assert d["magnetic"]["disturbed_fraction_after_reference"] == 0.0
    fl = np.loadtxt(tmp_path / "flags.csv", delimiter=",", skiprows=1)
    assert fl[:, 2].sum() > 0 and fl[:, 1].sum() == 0 and not (fl[:, 1] * fl[:, 2]).any()


def test_the_ferraris_session_is_deg_s(shared_data, tmp_path):
    f = shared_data / "imu_calibration_ferraris" / "example_ferraris_session.csv"
    r = runner.invoke(app, ["fuse", str(f), "--mode", "6d", "--rate-hz", "102.4", "-o", str(tmp_path / "q.csv")])
    assert r.exit_code == 2 and "looks like deg/s" in r.output
    r = runner.invoke(app, ["fuse", str(f), "--mode", "6d", "--rate-hz", "102.4", "--gyr-unit", "deg/s",
                            "-o", str(tmp_path / "q.csv")])
    assert r.exit_code == 0, r.output


def test_the_pendulum_static_session_names_its_own_rate_option(tmp_path):
    """The issue: a static session without time_s asked for --rate-hz, an option calibrate-imu pendulum does not have."""
    for ax in "xyz":
        r = runner.invoke(app, ["pendulum", "simulate", str(tmp_path / f"{ax}.csv"), "--axis", ax, "--duration-s", "8"])
        assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["pendulum", "simulate-static", str(tmp_path / "s.csv")])
    assert r.exit_code == 0, r.output
    rows = (tmp_path / "s.csv").read_text().splitlines()
    (tmp_path / "s_notime.csv").write_text("\n".join(",".join(x.split(",")[1:]) for x in rows) + "\n")
    r = runner.invoke(app, ["calibrate-imu", "pendulum", *(str(tmp_path / f"{a}.csv") for a in "xyz"),
                            "--static", str(tmp_path / "s_notime.csv"), "-o", str(tmp_path / "cal.json")])
    assert r.exit_code == 2 and "--static-rate-hz" in r.output and "(--rate-hz" not in r.output, r.output
