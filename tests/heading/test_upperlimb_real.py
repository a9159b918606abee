"""The heading stage's default configuration on the real upper-limb data (skipped without ../shared/data).

Protocol and floors of issue 9 (docs/validation.md, "Heading stage"): README calibration
(N-pose 0-1 s of trial 01, functional trials 02-05), magnetometer prior on those plus 09
and 10, the example suit's ``[heading]``; RMSE after offset removal against the optical
ISB angles. The floors the default meets are asserted; the ones it misses are xfail with
the measured reason, so that a change that meets them shows up.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from ergocap.body.model import build_body_model
from ergocap.validation.upperlimb import load_trial, suit, trial_lag

from ..conftest import shared_data_dir

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from _heading_eval import FLOOR_DEG, TriadTruth, run_pipeline, score, section_shoulder_conditioning  # noqa: E402

pytestmark = pytest.mark.shared_data

#: (trial, DOF) cells of 11-18 that the default meets (every DOF of 18; the DOFs of 11-17
#: that moved > 20°). Since the elbow hinge sets the humerus frame and the wrist deviation
#: axis is checked against the N-pose (docs/validation.md, "Sensor-to-segment
#: construction"), 18 and 11 meet elbow pronation (8.1° and 2.3°, from 14.4° and 34.9°).
MET = [(18, d) for d in FLOOR_DEG] + [
    (11, "right_shoulder_flexion"), (11, "right_elbow_flexion"), (11, "right_elbow_pronation"),
    (11, "right_wrist_flexion"), (12, "right_elbow_pronation"), (13, "right_shoulder_abduction"),
    (13, "right_shoulder_rotation"), (13, "right_elbow_flexion"), (13, "right_elbow_pronation"),
    (13, "right_wrist_flexion"), (14, "right_shoulder_abduction"), (14, "right_elbow_pronation"),
    (15, "right_shoulder_rotation"), (15, "right_elbow_pronation"), (15, "right_wrist_deviation"),
    (16, "right_elbow_pronation"), (17, "right_wrist_deviation"),
]
MISSED = {
    (13, "right_shoulder_flexion"): "flexion to overhead; the optical oracle gets 6.33°",
    (14, "right_shoulder_flexion"): "gimbal lock of the ZXY shoulder at 90° abduction",
    (14, "right_shoulder_rotation"): "gimbal lock of the ZXY shoulder at 90° abduction",
    (15, "right_wrist_flexion"): "the hand IMU disagrees with its own triad (16.8° RMS)",
    (16, "right_wrist_flexion"): "15 % gain shortfall of the forearm and hand IMUs' own orientations",
    (17, "right_wrist_flexion"): "24° of cross-talk motion; 7.7-9.1° with every construction equal on 01-10",
}


@pytest.fixture(scope="module")
def data():
    root = shared_data_dir() / "upperlimb_imu_optical"
    trials = {n: load_trial(root, n) for n in (1, 2, 3, 4, 5, 6, 9, 10, *range(11, 19))}
    lags = {n: trial_lag(trials[n]) for n in trials if n != 2}
    s_default, s_plain = suit(), suit(vcs_heading=None)
    body = build_body_model(list(s_plain.segments), height_m=1.75)
    run = run_pipeline(trials, s_default, numbers=[5, 6, *range(11, 19)])
    return trials, lags, run, score(run, trials, lags, s_plain, body), s_plain, body


def test_gimbal_lock_is_flagged_where_it_is_and_only_there(data):
    """Trial 14 (abduction to 90°) comes near the ZXY shoulder's singularity, the others do
    not; there the orientation is right while flexion and rotation are not."""
    from ergocap.kinematics import compute_kinematics
    from ergocap.pipeline.pipeline import kinematics_notes

    trials, lags, run, _, s_plain, body = data
    for n in range(11, 19):
        notes = kinematics_notes(compute_kinematics(run.recordings[n], s_plain, run.calibration, body))
        lock = [t for t in notes if "gimbal lock" in t]
        assert bool(lock) == (n == 14), (n, lock)
    n14 = kinematics_notes(compute_kinematics(run.recordings[14], s_plain, run.calibration, body))
    assert any(t.startswith("right shoulder: abduction within 15° of ±90°") for t in n14)
    _, figs = section_shoulder_conditioning(run, trials, lags, s_plain, body, numbers=(13, 14, 18))
    f = figs[14]
    assert 0.15 < f["near_share"] < 0.5
    assert f["geodesic_rms_deg"] < 8.0  # the orientation, decomposition-free
    inside = f["in"]["right_shoulder_flexion"].rmse_rad
    outside = f["out"]["right_shoulder_flexion"].rmse_rad
    assert math.degrees(inside) > 30.0 and inside > 4 * outside  # the decomposition, not the orientation
    assert figs[18]["near_share"] == 0.0 and figs[18]["geodesic_rms_deg"] < 5.0


@pytest.mark.parametrize("cell", MET, ids=lambda c: f"{c[0]}-{c[1]}")
def test_floor_met(data, cell):
    n, d = cell
    c = data[3][n][d]
    assert math.degrees(c.rmse_rad) <= FLOOR_DEG[d], (n, d, math.degrees(c.rmse_rad))
    if n == 18 or math.degrees(c.range_optical_rad) > 20:
        assert c.correlation > 0  # the right sign


@pytest.mark.parametrize("cell", list(MISSED), ids=lambda c: f"{c[0]}-{c[1]}")
def test_floor_missed(data, cell, request):
    request.applymarker(pytest.mark.xfail(reason=MISSED[cell], strict=True))
    n, d = cell
    assert math.degrees(data[3][n][d].rmse_rad) <= FLOOR_DEG[d]


def test_every_dof_that_moved_has_the_right_sign_but_one(data):
    wrong = {(n, d) for n, comps in data[3].items() for d, c in comps.items()
             if math.degrees(c.range_optical_rad) > 20 and not c.correlation > 0}
    # 15 wrist flexion: the hand IMU's own error (16.8° RMS against its triad) exceeds the
    # 34° of cross-talk motion; every calibration variant has it.
    assert wrong == {(15, "right_wrist_flexion")}


def test_frames_are_anatomical_in_the_absolute_angle(data):
    """Mean offsets (IMU − optical) of elbow pronation and wrist flexion stay small on 11-18.

    Both sides use the same decomposition, so an anatomical IMU frame has no offset. Before
    the hinge moved to the humerus the pronation offset was +53…+89° (the N-pose humerus
    frame) and, with the oblique deviation axis, the wrist flexion offset +21…+32°.
    Measured now: pronation −6…+1°, wrist flexion −15…−5° (the N-pose's own 7° of flexion).
    """
    for n, comps in data[3].items():
        assert abs(math.degrees(comps["right_elbow_pronation"].offset_rad)) < 10.0, n
        assert abs(math.degrees(comps["right_wrist_flexion"].offset_rad)) < 18.0, n


def test_calibration_warns_about_the_humerus_and_rejects_the_oblique_deviation_axis(data):
    cal = data[2].calibration
    up = cal.segments["right_upper_arm"].quality
    assert up["elbow_flexion"]["through"] == "static pose" and 35 < up["change_deg"] < 55  # measured 44.2°
    assert cal.segments["right_forearm"].quality["change_deg"] < 10  # long axis from pronation: 4.9°
    rej = cal.segments["right_hand"].quality["secondary_rejected"]
    assert rej["movement"] == "wrist_deviation" and rej["twist_deg"] > 30  # measured 35.4°
    assert any(w.startswith("right_hand:") and "not used" in w for w in cal.warnings)
    assert any(w.startswith("right_upper_arm:") and "hinge axis is used" in w for w in cal.warnings)


def test_headings_against_the_triads(data):
    trials, lags, run, _, _, _ = data
    truth = TriadTruth(trials, lags)
    E = np.array([[truth.errors_deg(n, run.offsets[n], run.recordings[n])[s] for s in ("right_upper_arm", "right_forearm", "right_hand")]
                  for n in range(11, 19)])
    rms = np.sqrt(np.nanmean(E ** 2, axis=0))
    # Measured 1.9 / 14.0 / 8.4 (docs/validation.md); each DOT's own frame is 28-82° off.
    assert rms[0] < 3.0 and rms[1] < 16.0 and rms[2] < 10.0, rms


def test_disturbed_sensors_take_their_heading_from_the_joints_or_are_reported(data):
    """Trials 05 and 06: the forearm and hand sit in a field 0.6-0.8x the chest's. Where a
    joint constraint is excited, it gives the sensor its heading (06's elbow flexion moves
    the elbow and the wrist; 05's wrist deviation moves the wrist's second axis only), and the
    angles are right against the optical ones; where nothing holds (05's hand) the sensor is
    a gap and a warning names it and the span, with the reason."""
    from ergocap.validation.upperlimb import sensor_column

    trials, lags, run, _, s_plain, body = data
    res = score(run, trials, lags, s_plain, body, numbers=(5, 6))
    for n, warned, measured in ((5, {"right_hand"}, ("right_elbow_flexion", "right_elbow_pronation")),
                                (6, set(), ("right_elbow_flexion", "right_elbow_pronation", "right_wrist_flexion",
                                            "right_wrist_deviation"))):
        assert {w.sensor for w in run.reports[n].warnings} == warned, (n, run.reports[n].warnings)
        assert all("field strength" in w.reason for w in run.reports[n].warnings)
        rec = run.recordings[n]
        j = sensor_column(rec, "right_forearm")
        assert np.isfinite(rec.quat[:, j, 0]).mean() > 0.95 and np.any(run.offsets[n][:, j] != 0.0)
        for d in measured:
            assert math.degrees(res[n][d].rmse_rad) < 5.0, (n, d, math.degrees(res[n][d].rmse_rad))
    rep = run.reports[6].to_dict()
    assert "constraints" in rep.get("details", {}), rep.keys()
    assert not any(run.reports[n].warnings for n in range(11, 19))
