"""Live = batch, end to end: the same numbers from the CLI's batch path and from the live
service's path (``--live``), with the default calibration and with a heading re-fusion.

Each check runs a take through both and compares every cell: joint angles to 1e-6°
(the same empty cells), joint moments, and the OCRA indices of the assessment. Takes:
the bundled drinking trial and, when ``../shared`` is there, trials the repository does
not hold (12, 13, 15).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ergocap.errors import CalibrationError
from ergocap.pipeline import Pipeline
from ergocap.service.offline import run_offline

EX = Path(__file__).resolve().parents[2] / "examples" / "upperlimb_imu_optical"
T = EX / "trials"
FUNCTIONAL = {"elbow_flexion": T / "02_eFlexCali", "elbow_pronation": T / "03_eProCali",
              "wrist_flexion": T / "04_wFlexCali", "wrist_deviation": T / "05_wDevCali"}


@pytest.fixture(scope="module", params=["magnetometer+constraints", "magnetometer", "none", "vqf9d"])
def calibrated(request) -> Pipeline:
    p = Pipeline.from_files(EX / "suit.toml", task=EX / "drinking_task.toml")
    p.calibrate({"npose": (T / "01_N_cali", (0.0, 1.0))}, FUNCTIONAL, heading=request.param)
    return p


def _same_angles(batch, live) -> None:
    assert live.angle_names == batch.angle_names
    a, b = np.degrees(batch.angles_rad), np.degrees(live.angles_rad)
    assert np.array_equal(np.isnan(a), np.isnan(b))  # the same empty cells
    assert np.nanmax(np.abs(a - b)) <= 1e-6
    np.testing.assert_allclose(live.positions_m, batch.positions_m, atol=1e-9, equal_nan=True)


def test_kinematics_live_equals_batch_on_the_bundled_trial(calibrated):
    rec = calibrated.read(T / "18_drinking")
    _same_angles(calibrated.kinematics(rec), run_offline(calibrated, rec).kinematics())


def test_kinematics_live_equals_batch_on_unseen_trials(calibrated, shared_data):
    for name in ("12_elbowProtation", "13_shoulderFlexion", "15_shoulderRotation"):
        rec = calibrated.read(shared_data / "upperlimb_imu_optical" / "trials" / name)
        _same_angles(calibrated.kinematics(rec), run_offline(calibrated, rec).kinematics())


def test_the_heading_treatment_travels_with_the_calibration(calibrated):
    """The bug this guards against: a vqf9d calibration used on un-refused orientations
    (61° off live in the issue). Both paths apply it; neither takes the raw frames."""
    rec = calibrated.read(T / "18_drinking")
    other = "none" if calibrated.calibration.domain.heading.method == "vqf9d" else "vqf9d"
    p2 = Pipeline.from_files(EX / "suit.toml")
    p2.calibrate({"npose": (T / "01_N_cali", (0.0, 1.0))}, FUNCTIONAL, heading=other)
    mine, theirs = calibrated.kinematics(rec), p2.kinematics(rec)
    # The two frames really differ on this data (the DOTs' headings disagree by 20-80°) …
    assert np.nanmax(np.abs(np.degrees(mine.angles_rad - theirs.angles_rad))) > 10
    # … and each calibration's live run equals its own batch run, not the other's.
    _same_angles(mine, run_offline(calibrated, rec).kinematics())


def test_assess_live_gives_the_ocra_of_assess(calibrated):
    rec = calibrated.read(T / "18_drinking")
    batch = calibrated.assess(rec)
    live = run_offline(calibrated, rec).assessment()
    assert live.ocra.keys() == batch.ocra.keys()
    for limb in batch.ocra:
        assert live.ocra[limb].ocra_index == pytest.approx(batch.ocra[limb].ocra_index, abs=1e-9)
        assert live.ocra[limb].multipliers == pytest.approx(batch.ocra[limb].multipliers, abs=1e-12)
    assert live.verdict() == batch.verdict()
    for side in batch.rula:
        np.testing.assert_array_equal(live.rula[side].score, batch.rula[side].score)
        np.testing.assert_array_equal(live.reba[side].score, batch.reba[side].score)
    assert live.checklist == batch.checklist


def test_assess_live_with_a_hand_wrench_gives_the_batch_torques_and_ocra(calibrated):
    wrench = EX / "cup_wrench.csv"
    p = Pipeline.from_files(EX / "suit.toml", task=EX / "drinking_task.toml", ft_pose=EX / "cup_pose.toml")
    p.calibration = calibrated.calibration
    rec = p.read(T / "18_drinking")
    run = run_offline(p, rec, wrench)
    batch_tq = p.loads(rec, wrench)
    live_tq = run.loads()
    assert live_tq.names == batch_tq.names
    np.testing.assert_allclose(live_tq.torques_Nm, batch_tq.torques_Nm, atol=1e-9, equal_nan=True)
    batch, live = p.assess(rec, wrench), run.assessment()
    for limb in batch.ocra:
        assert live.ocra[limb].ocra_index == pytest.approx(batch.ocra[limb].ocra_index, abs=1e-9)
        assert live.ocra[limb].multipliers["force_multiplier"] == pytest.approx(
            batch.ocra[limb].multipliers["force_multiplier"], abs=1e-12)


def test_an_acausal_heading_calibration_is_refused_live_with_a_reason():
    p = Pipeline.from_files(EX / "suit.toml")
    p.calibrate({"npose": (T / "01_N_cali", (0.0, 1.0))}, heading="vqf9d_offline")
    rec = p.read(T / "18_drinking")
    assert np.isfinite(p.kinematics(rec).angles_rad).mean() > 0.99  # batch: fine
    run = run_offline(p, rec)  # live: every frame a gap, and the worker says why
    assert run.service.pipeline.stats.heading_gaps == rec.n_samples
    assert "acausal" in run.worker.coverage()["heading_error"]
    with pytest.raises(CalibrationError, match="acausal"):
        from ergocap.kinematics import LiveKinematics

        LiveKinematics(p.body, p.calibration, rate_hz=rec.rate_hz)


def test_a_window_cut_before_the_heading_treatment_is_refused():
    from ergocap.calibration import calibrate
    from ergocap.io import load_suit, read_trial

    suit = load_suit(EX / "suit.toml")
    npose = read_trial(T / "01_N_cali", format=suit.format).window(0, 1)
    with pytest.raises(CalibrationError, match="whole take"):
        calibrate(suit, {"npose": npose}, heading="vqf9d")
