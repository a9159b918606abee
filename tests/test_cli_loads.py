"""``ergocap loads`` on the bundled drinking trial with the synthetic cup, and ``ergocap limits``."""

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from ergocap.cli.main import app
from ergocap.io.table import read_table_csv

EX = Path(__file__).resolve().parents[1] / "examples" / "upperlimb_imu_optical"
T = EX / "trials"
runner = CliRunner()


@pytest.fixture(scope="module")
def cal(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli_loads")
    cal = out / "cal.json"
    r = runner.invoke(app, ["calibrate-body", str(EX / "suit.toml"), "--static", f"npose={T / '01_N_cali'}:0-1",
                            "--functional", f"elbow_flexion={T / '02_eFlexCali'}", "-o", str(cal)])
    assert r.exit_code == 0, r.output
    return cal


def _loads(cal, out, *extra):
    return runner.invoke(app, ["loads", str(T / "18_drinking"), "--suit", str(EX / "suit.toml"), "--calibration", str(cal),
                               "-o", str(out), "--mass-kg", "75", *extra])


def test_loads_with_the_cup(cal, tmp_path):
    out = tmp_path / "tq.csv"
    r = _loads(cal, out, "--wrench", str(EX / "cup_wrench.csv"), "--ft-pose", str(EX / "cup_pose.toml"))
    assert r.exit_code == 0, r.output
    tab = read_table_csv(out)
    names = [k for k in tab if k != "time_s"]
    assert names[:3] == ["right_shoulder_flexion_Nm", "right_shoulder_abduction_Nm", "right_shoulder_rotation_Nm"]
    assert len(names) == 9 and tab["time_s"].size == 2999
    assert np.isfinite(np.stack(list(tab.values()))).all()  # the wrench covers the whole trial
    assert "50 Hz" in r.output and "120 Hz" in r.output and "gyroscopes" in r.output
    r0 = _loads(cal, tmp_path / "tq0.csv")
    tab0 = read_table_csv(tmp_path / "tq0.csv")
    # The cup (≈2.9 N in the hand) adds a moment about the elbow's axes across the forearm.
    # Which of the two carries it depends on the humerus frame: with the example suit's
    # heading stage (one earth frame for all IMUs) the N-pose humerus frame, ~45° from the
    # epicondyle axis on this subject (docs/validation.md, "Heading stage"), reads most of it
    # as "abduction"; the magnitude is the physical figure.
    d = np.hypot(np.mean(tab["right_elbow_flexion_Nm"] - tab0["right_elbow_flexion_Nm"]),
                 np.mean(tab["right_elbow_abduction_Nm"] - tab0["right_elbow_abduction_Nm"]))
    assert 0.2 < d < 1.5, d


def test_loads_wrench_gap_is_stated_and_empty(cal, tmp_path):
    src = (EX / "cup_wrench.csv").read_text().splitlines()
    ft = tmp_path / "gap.csv"
    ft.write_text("\n".join(src[:200] + src[300:]) + "\n")  # 2 s missing
    out = tmp_path / "tq.csv"
    r = _loads(cal, out, "--wrench", str(ft), "--ft-pose", str(EX / "cup_pose.toml"))
    assert r.exit_code == 0, r.output
    assert "gaps" in r.output and "empty cells" in r.output
    tab = read_table_csv(out)
    gap = (tab["time_s"] > 4.0) & (tab["time_s"] < 5.9)
    assert np.isnan(tab["right_wrist_flexion_Nm"][gap]).all()
    assert np.isfinite(tab["right_wrist_flexion_Nm"][~gap & (tab["time_s"] < 3.9)]).all()


def test_loads_bad_wrench_file_is_a_named_error(cal, tmp_path):
    ft = tmp_path / "bad.csv"
    ft.write_text("time_s,fx_N,fy_N,fz_N,tx_Nm,ty_Nm,tz_Nm\n0,0,0,-3,0,0,0\n0.02,0,zero,-3,0,0,0\n")
    r = _loads(cal, tmp_path / "x.csv", "--wrench", str(ft))
    assert r.exit_code == 2
    assert "bad.csv" in r.output and "line 3" in r.output and "fy_N" in r.output


def test_limits_json_lists_table9_and_the_torque_limits():
    r = runner.invoke(app, ["limits", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    rows = d["activities"]
    assert len(rows) == 11
    assert {"activity", "mean_N", "sd_N", "fb_N"} <= set(rows[0])
    assert rows[1]["activity"] == "Arm work, sitting: upwards" and abs(rows[1]["fb_N"] - 50) < 0.5
    # the torque limits without --height-m: at the default stature, and it says so
    assert d["stature"] == {"height_m": 1.75, "given": False, "note": "default stature 1.75 m (--height-m not given)"}
    assert d["joint_torque_limits_Nm"]["shoulder_flexion"] == pytest.approx(17.9025, abs=1e-3)
    r = runner.invoke(app, ["limits", "--json", "--height-m", "1.72"])
    d = json.loads(r.stdout)
    assert d["activities"][1]["joint_torques_Nm"]["shoulder_flexion"] == pytest.approx(-21.844, abs=1e-3)
    assert d["stature"]["given"] and d["stature"]["height_m"] == 1.72


def test_limits_table_goes_to_stdout_in_full(tmp_path):
    """``ergocap limits > f.txt``: the tables are results (stdout), tab-separated and whole when not a terminal."""
    import subprocess
    import sys

    f = tmp_path / "f.txt"
    with f.open("w") as fh:
        r = subprocess.run([sys.executable, "-m", "ergocap", "limits"], stdout=fh, stderr=subprocess.PIPE, text=True)
    assert r.returncode == 0, r.stderr
    lines = f.read_text().splitlines()
    assert "activity\tmean N\tSD N\tF_B N\tprinted" in lines
    assert "Arm work, sitting: pushing without trunk support\t78.0\t42.7\t62.0\t62" in lines
    assert "shoulder flexion\t17.90" in lines
    assert "default stature" in r.stderr and "…" not in f.read_text()
