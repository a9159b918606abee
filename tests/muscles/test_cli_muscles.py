"""``ergocap muscles`` and ``ergocap assess --muscles`` end to end."""

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from ergocap.cli.main import app
from ergocap.io.table import read_table_csv, write_table_csv
from ergocap.loads import write_wrench_csv

pytest.importorskip("mujoco")
EX = Path(__file__).resolve().parents[2] / "examples" / "upperlimb_imu_optical"


def _angles(tmp_path, n=240):
    t = np.arange(n) / 60.0
    p = tmp_path / "angles.csv"
    write_table_csv(p, {"time_s": t, "right_shoulder_flexion_deg": 30 + 20 * np.sin(t),
                        "right_shoulder_abduction_deg": np.full(n, 30.0), "right_shoulder_rotation_deg": np.zeros(n),
                        "right_elbow_flexion_deg": np.full(n, 90.0), "right_elbow_pronation_deg": np.zeros(n)})
    return p, t


def test_muscles_on_myoarm_with_a_hand_load(tmp_path):
    motion, t = _angles(tmp_path)
    out0, out1 = tmp_path / "a0.csv", tmp_path / "a1.csv"
    r = CliRunner().invoke(app, ["muscles", str(motion), "-o", str(out0)])
    assert r.exit_code == 0, r.output
    ft = tmp_path / "ft.csv"
    w = np.zeros((t.size, 6))
    w[:, 0] = -30.0  # elbow at 90°, thumb up: the hand BCS -x points down (30 N hanging from the hand)
    write_wrench_csv(ft, t, w)
    r = CliRunner().invoke(app, ["muscles", str(motion), "-o", str(out1), "--wrench", str(ft), "--json"])
    assert r.exit_code == 0, r.output
    a0, a1 = read_table_csv(out0), read_table_csv(out1)
    assert list(a0)[0] == "time_s" and "DELT2" in a0 and len(a0) == 64  # time + 63 muscles, no reserve needed
    assert not any(k.startswith("reserve_") for k in a1)
    assert np.mean(a1["DELT2"]) > np.mean(a0["DELT2"]) and np.mean(a1["BRA"]) > np.mean(a0["BRA"])
    s = json.loads(r.stdout[r.stdout.index("{"):])
    assert s["reserve_frames"] == 0 and s["max_residual_Nm"] < 1e-6


def test_a_load_beyond_the_muscles_is_reported_as_reserves(tmp_path):
    motion, t = _angles(tmp_path, n=60)
    ft = tmp_path / "ft.csv"
    w = np.zeros((t.size, 6))
    w[:, 0] = -400.0  # 40 kg hanging from the hand at 90° of elbow flexion: beyond MyoArm's flexors
    write_wrench_csv(ft, t, w)
    out = tmp_path / "a.csv"
    r = CliRunner().invoke(app, ["muscles", str(motion), "-o", str(out), "--wrench", str(ft)])
    assert r.exit_code == 0, r.output
    tab = read_table_csv(out)
    res = [k for k in tab if k.startswith("reserve_")]
    assert len(res) == 7 and np.nanmax(np.abs(tab["reserve_elbow_flexion_r_Nm"])) > 5.0
    assert "need reserve moments" in r.output
    assert np.nanmax(tab["BRA"]) == pytest.approx(1.0)  # the helping muscles saturate first


def test_muscles_bad_input_is_one_line(tmp_path):
    r = CliRunner().invoke(app, ["muscles", str(tmp_path / "nope.csv"), "-o", str(tmp_path / "x.csv")])
    assert r.exit_code == 2 and "no such motion file" in r.output and "Traceback" not in r.output
    motion, _ = _angles(tmp_path)
    r = CliRunner().invoke(app, ["muscles", str(motion), "--model", "arm.xml", "-o", str(tmp_path / "x.csv")])
    assert r.exit_code == 2 and ".osim" in r.output


from tests.ergonomics.test_assess import calibration  # noqa: E402,F401  (the bundled arm's calibration fixture)


def test_drinking_report_shows_the_force_multiplier_from_muscles(calibration, tmp_path):
    task = tmp_path / "task.toml"
    task.write_text((EX / "drinking_task.toml").read_text().replace("borg = 1.0", ""))
    html, js = tmp_path / "r.html", tmp_path / "s.json"
    r = CliRunner().invoke(app, ["assess", str(EX / "trials" / "18_drinking"), "--suit", str(EX / "suit.toml"),
                                 "--calibration", str(calibration), "--task", str(task), "--muscles", "myoarm",
                                 "--wrench", str(EX / "cup_wrench.csv"), "--ft-pose", str(EX / "cup_pose.toml"),
                                 "-o", str(html), "--json", str(js)])
    assert r.exit_code == 0, r.output
    s = json.loads(js.read_text())
    src = s["ocra"]["right"]["sources"]["force_multiplier"]
    assert src.startswith("recording: muscle activity (MyoArm")
    mu = s["muscles"]["right"]
    assert mu["force_multiplier"] == pytest.approx(s["ocra"]["right"]["force_multiplier"], rel=1e-12)
    assert set(mu["joint_mvc_pct"]) == {"shoulder", "elbow", "wrist"}
    assert 0 < mu["joint_mvc_pct"][mu["joint"]] < 100 and mu["drivers"][0]["muscle"]
    text = html.read_text()
    assert "Force multiplier from muscle activity" in text and mu["drivers"][0]["muscle"] in text
