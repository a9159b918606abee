"""``ergocap assess`` end to end on the bundled drinking trial, and bad input on the recording."""

import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from ergocap.cli.main import app
from ergocap.ergonomics import assess, write_html
from ergocap.ergonomics.task import task_from_dict, load_task

EX = Path(__file__).resolve().parents[2] / "examples" / "upperlimb_imu_optical"


@pytest.fixture(scope="module")
def calibration(tmp_path_factory):
    out = tmp_path_factory.mktemp("cal") / "calibration.json"
    t = EX / "trials"
    r = CliRunner().invoke(app, [
        "calibrate-body", str(EX / "suit.toml"), "--static", f"npose={t / '01_N_cali'}:0-1",
        "--functional", f"elbow_flexion={t / '02_eFlexCali'}", "--functional", f"elbow_pronation={t / '03_eProCali'}",
        "--functional", f"wrist_flexion={t / '04_wFlexCali'}", "--functional", f"wrist_deviation={t / '05_wDevCali'}",
        "--heading-trial", str(t / "09_sEleCali"), "--heading-trial", str(t / "10_sProCali"),  # run.sh's protocol
        "-o", str(out)])
    assert r.exit_code == 0, r.output
    return out


def test_assess_drinking(calibration, tmp_path):
    html, js = tmp_path / "r.html", tmp_path / "s.json"
    r = CliRunner().invoke(app, ["assess", str(EX / "trials" / "18_drinking"), "--suit", str(EX / "suit.toml"),
                                 "--calibration", str(calibration), "--task", str(EX / "drinking_task.toml"),
                                 "-o", str(html), "--json", str(js)])
    assert r.exit_code == 0, r.output
    s = json.loads(js.read_text())
    o = s["ocra"]["right"]
    assert set(s["ocra"]) == {"right"}
    assert o["risk_band"] in ("green", "yellow", "red") and s["verdict"] == o["risk_band"]
    assert o["force_multiplier"] == pytest.approx(0.85)       # Borg 1
    assert o["repetitiveness_multiplier"] == 0.7               # cycle 5 s
    assert o["sources"]["posture_multiplier"].startswith("recording")
    assert s["cycles"]["period_s"] == pytest.approx(5.0, abs=1.0) and s["cycles"]["agrees"]
    assert s["rula"]["right"]["assumed_neutral"] and s["reba"]["right"]["max"] >= 1
    text = html.read_text()
    # self-contained: no external asset (only inline data: images; links in the text are citations)
    assert not re.search(r"""(src|href)=['"](?!data:)""", text)
    for h in ("Verdict", "OCRA index per upper limb", "Joint angles against the OCRA thresholds",
              "Time in each awkward zone", "RULA and REBA", "Notes and assumptions"):
        assert h in text


def _angles(n=2000, gap=0.0):
    names = ("right_shoulder_flexion", "right_shoulder_abduction", "right_elbow_flexion", "right_elbow_pronation",
             "right_wrist_flexion", "right_wrist_deviation")
    t = np.arange(n) / 100.0
    a = np.zeros((n, 6))
    a[:, 2] = np.radians(50 + 45 * np.sin(2 * np.pi * t / 5))
    if gap:
        a[: int(gap * n), :] = np.nan
    return t, names, a


TASK = """[shift]\nhours_without_adequate_recovery = 1\n[[tasks]]\nname = "x"\nnet_duration_min = 300
cycle_time_s = 5\n[tasks.right]\ntechnical_actions = 4\nborg = 2\n"""


def test_assess_gaps_and_torques(tmp_path):
    task = task_from_dict(tomllib.loads(TASK), "task.toml")
    t, names, a = _angles(gap=0.05)
    ass = assess(t, names, a, task, trial="synthetic")
    assert any("gaps" in n for n in ass.ocra["right"].notes)
    with pytest.raises(ValueError, match="gaps over 20 %"):
        assess(*_angles(gap=0.3), task, trial="synthetic")
    # torques: a stand-in loads result on the same clock gives the force multiplier (Eq. 11)
    # (its external-wrench part 30 % of the limit, the whole moment 50 %: the arm's weight is the rest)
    tq = {"time_s": t, "names": ["right_elbow_y_Nm"], "torques_Nm": np.full((t.size, 1), 0.5 * 22.0),
          "external_Nm": np.full((t.size, 1), 0.3 * 22.0), "limits_Nm": {"right_elbow_y": 22.0}}
    ass = assess(t, names, a, task, trial="synthetic", torques=tq)
    assert ass.ocra["right"].multipliers["force_multiplier"] == pytest.approx(0.35)
    axes = ass.summary()["torques"]["axes"]["right_elbow_y"]
    assert axes["external"]["mean_abs_Nm"] == pytest.approx(6.6) and axes["body"]["mean_abs_Nm"] == pytest.approx(4.4)
    # thesis 3.4.4's reading, the whole moment: 50 % of the limit -> the peak rule
    total = task_from_dict(dict(tomllib.loads(TASK), force_from_torques="total"), "task.toml")
    assert assess(t, names, a, total, torques=tq).ocra["right"].multipliers["force_multiplier"] == pytest.approx(0.01)
    with pytest.raises(ValueError, match="external-wrench part"):
        assess(t, names, a, task, torques={k: v for k, v in tq.items() if k != "external_Nm"})
    assert ass.ocra["right"].sources["force_multiplier"].startswith("recording")
    write_html(ass, tmp_path / "r.html")
    assert "Joint torques against their limits" in (tmp_path / "r.html").read_text()
    with pytest.raises(ValueError, match="clock"):
        assess(t, names, a, task, torques=dict(tq, time_s=t[::2], torques_Nm=tq["torques_Nm"][::2]))


def test_assess_with_wrench(calibration, tmp_path):
    """--wrench: Newton-Euler torques (ergocap.loads) over the EN 1005-3 limits give the force multiplier."""
    loads = pytest.importorskip("ergocap.loads")
    from ergocap.io import read_trial

    rec = read_trial(EX / "trials" / "18_drinking", format="movella_dot")
    ft = tmp_path / "ft.csv"
    w = np.zeros((rec.time_s.size, 6))
    w[:, 2] = -5.0  # a 5 N load at the hand
    loads.write_wrench_csv(ft, rec.time_s, w)
    task = tmp_path / "task.toml"
    task.write_text((EX / "drinking_task.toml").read_text().replace("borg = 1.0", ""))
    js = tmp_path / "s.json"
    r = CliRunner().invoke(app, ["assess", str(EX / "trials" / "18_drinking"), "--suit", str(EX / "suit.toml"),
                                 "--calibration", str(calibration), "--task", str(task), "--wrench", str(ft),
                                 "-o", str(tmp_path / "r.html"), "--json", str(js)])
    assert r.exit_code == 0, r.output
    s = json.loads(js.read_text())
    assert s["ocra"]["right"]["sources"]["force_multiplier"].startswith("recording")
    assert 0 < s["torques"]["mean_mvc_pct"]["right"] < 100
    assert "Joint torques against their limits" in (tmp_path / "r.html").read_text()
