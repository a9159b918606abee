"""The [heading] table of a suit file, the stage's artifact and what the body calibration keeps."""

from pathlib import Path

import numpy as np
import pytest

from ergocap.calibration import BodyCalibration, CalibrationDomain, HeadingSpec, SegmentCalibration, suit_heading
from ergocap.errors import ConfigError, InputError
from ergocap.frames import EarthFrame
from ergocap.heading import HeadingConfig, MagnetometerPrior, SensorPrior
from ergocap.heading.config import config_of
from ergocap.io import load_suit
from ergocap.rotations import identity

EX = Path(__file__).resolve().parents[2] / "examples"


def _suit(tmp_path, extra: str) -> Path:
    p = tmp_path / "suit.toml"
    p.write_text('name = "s"\n[vcs]\nsegment = "chest"\n[segments]\nchest = "a"\nright_upper_arm = "b"\n' + extra)
    return p


def test_old_suits_stay_valid_and_the_example_suit_carries_the_default(tmp_path):
    s = load_suit(_suit(tmp_path, ""))
    assert s.heading == {} and config_of(s).method == "none" and suit_heading(s).method == "none"
    ex = config_of(load_suit(EX / "upperlimb_imu_optical" / "suit.toml"))
    assert (ex.method, ex.reference, ex.gate, ex.hard_iron_prior_weight_s) == ("magnetometer+constraints", "chest", 0.2, 2.0)
    assert config_of(load_suit(EX / "opensense_walking" / "suit.toml")).method == "none"


def test_heading_table_is_parsed_and_checked(tmp_path):
    s = load_suit(_suit(tmp_path, '[heading]\nmethod = "magnetometer"\ngate = 0.3\ntau_s = inf\nepoch_s = 1\n'))
    c = config_of(s)
    assert c.gate == 0.3 and np.isinf(c.tau_s) and c.epoch_s == 1.0 and isinstance(c.epoch_s, float)
    assert c.to_dict()["tau_s"] == "inf"
    # the JSON form reads back, an unset reference (the VCS segment) included
    assert c.reference is None and "reference" not in c.to_dict() and HeadingConfig.from_table(c.to_dict()) == c
    for bad, msg in (('method = "compass"', "method"), ("gaze = 0.1", "unknown key 'gaze'"), ("gate = -1", "gate"),
                     ('gate = "x"', "expected a number"), ('reference = "pelvis"', "pelvis"), ('unresolved = "zero"', "unresolved")):
        with pytest.raises(ConfigError, match=msg):  # refused when the pipeline reads the suit's heading
            body = bad if bad.startswith("method") else f'method = "magnetometer"\n{bad}'
            s = load_suit(_suit(tmp_path, f"[heading]\n{body}\n"))
            suit_heading(s)
    with pytest.raises(ConfigError, match="epoch_s"):
        HeadingConfig(epoch_s=0.0)


def test_prior_and_calibration_round_trip(tmp_path):
    sp = SensorPrior("dev1", np.array([0.1, -0.2, 0.05]), np.diag([100.0, 200.0, 5.0]), 0.93, np.radians(66.0), 3, 12.5)
    prior = MagnetometerPrior({"right_upper_arm": sp}, "a.u.", ["t1", "t2"], ["t2: right_hand: field 0.6x"])
    path = tmp_path / "prior.json"
    prior.save(path)
    back = MagnetometerPrior.load(path)
    assert back.sensors["right_upper_arm"].excitation_s == 12.5 and back.excluded == prior.excluded
    np.testing.assert_array_equal(back.sensors["right_upper_arm"].info, sp.info)
    assert back.sensors["right_upper_arm"].dip_rad == pytest.approx(sp.dip_rad)
    with pytest.raises(InputError, match="format"):
        MagnetometerPrior.from_dict({"format": "x"})
    spec = HeadingSpec("magnetometer", {"config": HeadingConfig(method="magnetometer").to_dict(), "prior": prior.to_dict()})
    cal = BodyCalibration(identity(), {"chest": SegmentCalibration(identity(), "npose")}, warnings=["hand: far"],
                          domain=CalibrationDomain(EarthFrame("magnetometer", "ENU"), spec))
    cal.save(tmp_path / "cal.json")
    again = BodyCalibration.load(tmp_path / "cal.json")
    assert again.warnings == ["hand: far"]
    assert again.domain.heading.params["prior"]["sensors"]["right_upper_arm"]["sensor_id"] == "dev1"
    # Calibrations written before the warnings field read as before.
    d = cal.to_dict()
    del d["warnings"]
    assert BodyCalibration.from_dict(d).warnings == []


def test_a_constraints_method_carries_its_joint_axes_in_the_calibration(tmp_path):
    """The example suit's method uses the elbow's and wrist's constraints; their axes come from
    the body calibration and travel with it (saved, reloaded, summarised in one line), so every
    later take uses them; damaged axes are refused with the entry and field named."""
    from ergocap.heading.constraints import axes_from_list
    from ergocap.pipeline import Pipeline

    t = EX / "upperlimb_imu_optical" / "trials"
    p = Pipeline.from_files(EX / "upperlimb_imu_optical" / "suit.toml")
    cal = p.calibrate({"npose": (t / "01_N_cali", (0.0, 1.0))},
                      {"elbow_flexion": t / "02_eFlexCali", "elbow_pronation": t / "03_eProCali",
                       "wrist_flexion": t / "04_wFlexCali", "wrist_deviation": t / "05_wDevCali"})
    cal.save(tmp_path / "cal.json")
    back = BodyCalibration.load(tmp_path / "cal.json")
    axes = axes_from_list(back.domain.heading.params["joint_axes"])
    assert [(a.joint, a.parent, a.child, a.kind) for a in axes] == [
        ("elbow", "right_upper_arm", "right_forearm", "2dof"), ("wrist", "right_forearm", "right_hand", "2dof")]
    # the elbow's flexion axis in the upper-arm IMU's case is the humerus frame's y (BCS axis 1)
    from ergocap.rotations import as_matrix
    assert np.allclose(axes[0].axis_parent, as_matrix(back.segments["right_upper_arm"].q_TRF_BCS)[:, 1])
    line = back.domain.describe()
    assert "joint constraints of elbow, wrist" in line and "axis_parent" not in line
    good = back.domain.heading.params["joint_axes"]
    for bad, msg in ((dict(good[0], axis_child=[1.0, 0.0]), r"joint_axes\[0\]: field 'axis_child' must be 3 numbers"),
                     (dict(good[0], axis_parent=[2.0, 0.0, 0.0]), r"joint_axes\[0\]: field 'axis_parent' must be a unit vector"),
                     (dict(good[0], joint="shoulder"), r"joint_axes\[0\]: joint 'shoulder'")):
        with pytest.raises(InputError, match=msg):
            axes_from_list([bad])
    import json

    d = json.loads((tmp_path / "cal.json").read_text())
    d["domain"]["heading"]["params"]["joint_axes"][1]["axis_child"] = "up"
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(InputError, match=r"bad.json.*joint_axes\[1\]: field 'axis_child' must be 3 numbers"):
        BodyCalibration.load(tmp_path / "bad.json")
