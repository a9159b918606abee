"""The CLI on the bundled real example (examples/upperlimb_imu_optical): calibrate, then kinematics."""

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from ergocap.calibration import BodyCalibration
from ergocap.cli.main import app
from ergocap.io.table import read_table_csv

EX = Path(__file__).resolve().parents[1] / "examples" / "upperlimb_imu_optical"
T = EX / "trials"
runner = CliRunner()


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli")
    cal = out / "cal.json"
    r = runner.invoke(app, [
        "calibrate-body", str(EX / "suit.toml"),
        "--static", f"npose={T / '01_N_cali'}:0-1",
        "--functional", f"elbow_flexion={T / '02_eFlexCali'}",
        "--functional", f"elbow_pronation={T / '03_eProCali'}",
        "--functional", f"wrist_flexion={T / '04_wFlexCali'}",
        "--functional", f"wrist_deviation={T / '05_wDevCali'}",
        "-o", str(cal),
    ])
    assert r.exit_code == 0, r.output
    return out, cal


def test_calibrate_body_writes_a_complete_artifact(calibrated):
    _, cal = calibrated
    c = BodyCalibration.load(cal)
    assert set(c.segments) == {"chest", "right_upper_arm", "right_forearm", "right_hand"}
    f = c.segments["right_forearm"]
    # The elbow hinge sets the humerus (through the N-pose); the forearm takes its long axis from pronation.
    assert f.method == "npose+elbow_pronation"
    assert c.segments["right_upper_arm"].method == "npose+elbow_flexion"
    assert f.quality["elbow_flexion"]["planarity"] > 0.8  # a clean hinge movement
    assert "heading_correction_deg" not in c.vcs["quality"]  # the suit anchors the heading on the trunk IMU
    assert c.vcs["quality"]["forward_tilt_deg"] == pytest.approx(34.6, abs=1.0)  # the IMU leans on the sternum
    assert [s["kind"] for s in c.sources].count("functional") == 4
    assert c.sources[0]["trial"].endswith("01_N_cali")


def test_kinematics_on_the_drinking_trial(calibrated):
    out, cal = calibrated
    angles, pos, png = out / "a.csv", out / "p.csv", out / "a.png"
    r = runner.invoke(app, ["kinematics", str(T / "18_drinking"), "--suit", str(EX / "suit.toml"),
                            "--calibration", str(cal), "-o", str(angles), "--positions", str(pos), "--plot", str(png)])
    assert r.exit_code == 0, r.output
    a = read_table_csv(angles)
    for col in ("right_shoulder_flexion_deg", "right_shoulder_abduction_deg", "right_shoulder_rotation_deg",
                "right_elbow_flexion_deg", "right_elbow_pronation_deg", "right_wrist_flexion_deg",
                "right_wrist_deviation_deg"):
        assert col in a
    assert a["time_s"][0] == 0.0
    assert np.all(np.diff(a["time_s"]) > 0)
    # Drinking brings the hand to the mouth: the elbow flexes far more than it extends.
    el = a["right_elbow_flexion_deg"]
    assert np.nanpercentile(el, 99) > 90
    assert np.nanpercentile(el, 1) > -20
    p = read_table_csv(pos)
    # The hand tip rises above the elbow while drinking.
    assert np.nanmax(p["right_fingertip_z_m"] - p["right_elbow_z_m"]) > 0.05
    assert png.stat().st_size > 10_000


def test_bad_inputs_give_named_errors(tmp_path, calibrated):
    _, cal = calibrated
    r = runner.invoke(app, ["calibrate-body", str(EX / "suit.toml"), "--static", f"zpose={T / '01_N_cali'}", "-o", str(tmp_path / "c.json")])
    assert r.exit_code == 2 and "zpose" in r.output
    # A trial folder missing the hand sensor: the error names the segment and its pattern.
    part = tmp_path / "partial"
    part.mkdir()
    for f in (T / "01_N_cali").iterdir():
        if not f.name.startswith("5RHA"):
            (part / f.name).write_bytes(f.read_bytes())
    r = runner.invoke(app, ["calibrate-body", str(EX / "suit.toml"), "--static", f"npose={part}", "-o", str(tmp_path / "c.json")])
    assert r.exit_code == 2 and "right_hand" in r.output and "5RHA_*" in r.output
    # Too little motion in a functional trial.
    r = runner.invoke(app, ["calibrate-body", str(EX / "suit.toml"), "--static", f"npose={T / '01_N_cali'}",
                            "--functional", f"elbow_flexion={T / '01_N_cali'}", "-o", str(tmp_path / "c.json")])
    assert r.exit_code == 4 and "too little motion" in r.output  # CalibrationError
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    r = runner.invoke(app, ["kinematics", str(T / "18_drinking"), "--suit", str(EX / "suit.toml"), "--calibration", str(bad), "-o", str(tmp_path / "a.csv")])
    assert r.exit_code == 2 and "bad.json" in r.output and "line 1" in r.output


def test_heading_alignment_is_recorded_and_reused(tmp_path):
    """--heading-alignment vqf9d re-fuses every take; kinematics applies the calibration's choice itself."""
    from ergocap.fusion import fuse
    from ergocap.io import load_suit, read_trial
    from ergocap.kinematics import compute_kinematics
    from ergocap.body import build_body_model

    cal = tmp_path / "cal.json"
    r = runner.invoke(app, ["calibrate-body", str(EX / "suit.toml"), "--static", f"npose={T / '01_N_cali'}:0-1",
                            "--functional", f"wrist_deviation={T / '05_wDevCali'}", "--heading-alignment", "vqf9d",
                            "-o", str(cal)])
    assert r.exit_code == 0, r.output
    c = BodyCalibration.load(cal)
    assert c.domain.heading.method == "vqf9d" and c.domain.earth.shared
    out = tmp_path / "a.csv"
    r = runner.invoke(app, ["kinematics", str(T / "18_drinking"), "--suit", str(EX / "suit.toml"),
                            "--calibration", str(cal), "-o", str(out)])
    assert r.exit_code == 0, r.output
    # Oracle: the take fused online with VQF 9D directly (fusion stage), then kinematics.
    suit = load_suit(EX / "suit.toml")
    fused = fuse(read_trial(T / "18_drinking", format=suit.format), "9d").recording
    ref = compute_kinematics(fused, suit, c, build_body_model(list(suit.segments), 1.75))
    got = read_table_csv(out)
    for i, n in enumerate(ref.angle_names):
        np.testing.assert_allclose(got[f"{n}_deg"], np.degrees(ref.angles_rad[:, i]), atol=1e-5, equal_nan=True)
    r = runner.invoke(app, ["calibrate-body", str(EX / "suit.toml"), "--static", f"npose={T / '01_N_cali'}",
                            "--heading-alignment", "magic", "-o", str(cal)])
    assert r.exit_code == 3 and "magic" in r.output  # ConfigError: an unknown heading method
