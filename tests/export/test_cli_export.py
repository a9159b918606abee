"""``ergocap export`` and ``ergocap kinematics --mot-model`` on the bundled upper-limb trial."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from ergocap.cli.main import app
from ergocap.io import read_mot
from ergocap.io.table import read_table_csv

from .conftest import UPPER

runner = CliRunner()
TRIAL = UPPER / "trials" / "18_drinking"
SUIT = UPPER / "suit.toml"


@pytest.fixture(scope="module")
def cal(upper_limb, tmp_path_factory):
    p, _ = upper_limb
    path = tmp_path_factory.mktemp("cal") / "cal.json"
    p.calibration.save(path)
    return path


def test_mapping_table(arm26):
    r = runner.invoke(app, ["export", "--mapping", "--mot-model", str(arm26), "--suit", str(SUIT)])
    assert r.exit_code == 0, r.output
    rows = {ln.split("\t")[0]: ln.split("\t") for ln in r.stdout.splitlines()[1:]}
    assert rows["r_shoulder_elev"][1] == "right_shoulder_flexion" and rows["r_elbow_flex"][1] == "right_elbow_flexion"


def test_export_from_a_trial(cal, arm26, tmp_path):
    out = tmp_path
    r = runner.invoke(app, ["export", str(TRIAL), "--suit", str(SUIT), "--calibration", str(cal),
                            "--mot-model", str(arm26), "--mot", str(out / "d.mot"), "--trc", str(out / "d.trc"),
                            "--c3d", str(out / "d.c3d"), "--bvh", str(out / "d.bvh"), "--opensim-dir", str(out / "osim"),
                            "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    assert summary["motion"]["fitted"] == ["r_shoulder_elev", "r_elbow_flex"]
    assert set(summary["written"]) == {"mot", "trc", "c3d", "bvh", "opensim_trc", "marker_set", "scale_setup", "ik_setup"}
    mot = read_mot(out / "d.mot")
    assert list(mot.columns) == ["r_shoulder_elev", "r_elbow_flex"] and mot.header.get("inDegrees") == "yes"
    assert np.nanmax(mot.columns["r_elbow_flex"]) > 80  # the drinking task flexes the elbow past 90°
    assert (out / "osim" / "18_drinking_scale_setup.xml").exists()


def test_kinematics_mot_model_and_export_from_its_table(cal, rajagopal, tmp_path):
    angles, mot = tmp_path / "a.csv", tmp_path / "raj.mot"
    r = runner.invoke(app, ["kinematics", str(TRIAL), "--suit", str(SUIT), "--calibration", str(cal), "-o", str(angles),
                            "--mot", str(mot), "--mot-model", str(rajagopal), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)  # stdout is the JSON alone (the mapping table is left out, notes on stderr)
    assert d["files"]["mot"] == str(mot) and d["mot_model"]["motion"]["clamped_frames"]["pro_sup_r"] > 0
    assert {row["coordinate"] for row in d["mot_model"]["mapping"]} >= {"arm_flex_r", "pro_sup_r"}
    m = read_mot(mot)
    assert list(m.columns)[:3] == ["pelvis_tilt", "pelvis_list", "pelvis_rotation"] and "arm_flex_r" in m.columns
    a = read_table_csv(angles)
    np.testing.assert_allclose(m.columns["arm_flex_r"], a["right_shoulder_flexion_deg"], atol=1e-4)
    np.testing.assert_allclose(m.columns["arm_add_r"], -a["right_shoulder_abduction_deg"], atol=1e-4)
    assert "pro_sup_r" in r.output  # the clamped pronation is reported
    # The table alone (no suit): the root held at neutral, the same shoulder coordinates.
    mot2 = tmp_path / "raj2.mot"
    r = runner.invoke(app, ["export", str(angles), "--mot-model", str(rajagopal), "--mot", str(mot2),
                            "--trc", str(tmp_path / "t.trc")])
    assert r.exit_code == 0, r.output
    m2 = read_mot(mot2)
    np.testing.assert_allclose(m2.columns["arm_flex_r"], m.columns["arm_flex_r"], atol=1e-3)
    assert np.all(m2.columns["pelvis_tilt"] == 0.0)


@pytest.mark.parametrize("args, message", [
    (["--mot", "x.mot"], "need --mot-model"),
    (["--trc", "x.trc", "--suit", str(SUIT)], "both --suit and --calibration"),
    (["--mot-model", "missing.osim", "--mot", "x.mot"], "missing.osim"),
])
def test_errors_are_one_line(args, message, cal, tmp_path):
    src = tmp_path / "a.csv"
    src.write_text("time_s,right_elbow_flexion_deg,right_elbow_pronation_deg\n0,1,2\n0.01,1,2\n")
    r = runner.invoke(app, ["export", str(src), *args])
    assert r.exit_code == 2, r.output
    assert message in r.output and "Traceback" not in r.output


def test_kinematics_mot_model_needs_mot(cal, arm26, tmp_path):
    r = runner.invoke(app, ["kinematics", str(TRIAL), "--suit", str(SUIT), "--calibration", str(cal),
                            "-o", str(tmp_path / "a.csv"), "--mot-model", str(arm26)])
    assert r.exit_code == 2 and "--mot-model needs --mot" in r.output


def test_kinematics_and_export_write_the_same_bvh(cal, tmp_path):
    """One BVH writer: ``kinematics --bvh`` and ``export --bvh`` give the same file, leaf End Sites included."""
    a, b = tmp_path / "k.bvh", tmp_path / "e.bvh"
    r = runner.invoke(app, ["kinematics", str(TRIAL), "--suit", str(SUIT), "--calibration", str(cal),
                            "-o", str(tmp_path / "a.csv"), "--bvh", str(a)])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["export", str(TRIAL), "--suit", str(SUIT), "--calibration", str(cal), "--bvh", str(b)])
    assert r.exit_code == 0, r.output
    assert a.read_text() == b.read_text()
    assert "End Site" in a.read_text()  # the hand (the arm suit's leaf) ends at its end point
