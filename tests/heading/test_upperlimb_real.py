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
from _heading_eval import FLOOR_DEG, TriadTruth, run_pipeline, score  # noqa: E402

pytestmark = pytest.mark.shared_data

#: (trial, DOF) cells of 11-18 that the default meets (every DOF of 18 but pronation; the
#: DOFs of 11-17 that moved > 20°).
MET = [(18, d) for d in FLOOR_DEG if d != "right_elbow_pronation"] + [
    (11, "right_shoulder_flexion"), (11, "right_elbow_flexion"), (11, "right_wrist_flexion"),
    (12, "right_elbow_pronation"), (13, "right_shoulder_abduction"), (13, "right_shoulder_rotation"),
    (13, "right_elbow_pronation"), (13, "right_wrist_flexion"), (14, "right_shoulder_abduction"),
    (14, "right_elbow_pronation"), (15, "right_shoulder_rotation"), (15, "right_elbow_pronation"),
    (15, "right_wrist_deviation"), (16, "right_elbow_pronation"),
]
MISSED = {
    (18, "right_elbow_pronation"): "N-pose humerus frame ~45° from the epicondyle axis (25.9° with the triads' headings)",
    (11, "right_elbow_pronation"): "the same humerus frame through 135° of elbow flexion",
    (13, "right_shoulder_flexion"): "flexion to overhead; the optical oracle gets 6.33°",
    (13, "right_elbow_flexion"): "21° of elbow motion during the overhead flexion; the optical oracle gets 5.79°",
    (14, "right_shoulder_flexion"): "gimbal lock of the ZXY shoulder at 90° abduction",
    (14, "right_shoulder_rotation"): "gimbal lock of the ZXY shoulder at 90° abduction",
    (15, "right_wrist_flexion"): "the hand IMU disagrees with its own triad (16.8° RMS)",
    (16, "right_wrist_flexion"): "15 % gain shortfall of the forearm and hand IMUs' own orientations",
    (17, "right_wrist_flexion"): "the README protocol's functional wrist axes (6.9° with the N-pose frames)",
    (17, "right_wrist_deviation"): "the README protocol's functional wrist axes (5.9° with the N-pose frames)",
}


@pytest.fixture(scope="module")
def data():
    root = shared_data_dir() / "upperlimb_imu_optical"
    trials = {n: load_trial(root, n) for n in (1, 2, 3, 4, 5, 6, 9, 10, *range(11, 19))}
    lags = {n: trial_lag(trials[n]) for n in trials if n != 2}
    s_default, s_plain = suit(), suit(vcs_heading=None)
    body = build_body_model(list(s_plain.segments), height_m=1.75)
    run = run_pipeline(trials, s_default, numbers=[5, 6, *range(11, 19)])
    return trials, lags, run, score(run, trials, lags, s_plain, body)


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


def test_every_dof_that_moved_has_the_right_sign_but_two(data):
    wrong = {(n, d) for n, comps in data[3].items() for d, c in comps.items()
             if math.degrees(c.range_optical_rad) > 20 and not c.correlation > 0}
    assert wrong == {(11, "right_elbow_pronation"), (15, "right_wrist_flexion")}


def test_headings_against_the_triads(data):
    trials, lags, run, _ = data
    truth = TriadTruth(trials, lags)
    E = np.array([[truth.errors_deg(n, run.offsets[n], run.recordings[n])[s] for s in ("right_upper_arm", "right_forearm", "right_hand")]
                  for n in range(11, 19)])
    rms = np.sqrt(np.nanmean(E ** 2, axis=0))
    # Measured 1.9 / 14.0 / 8.4 (docs/validation.md); each DOT's own frame is 28-82° off.
    assert rms[0] < 3.0 and rms[1] < 16.0 and rms[2] < 10.0, rms


def test_disturbed_trials_are_reported_not_corrected(data):
    _, _, run, _ = data
    for n in (5, 6):
        flagged = {w.sensor for w in run.reports[n].warnings}
        assert {"right_forearm", "right_hand"} <= flagged, (n, run.reports[n].warnings)
        assert all("field strength" in w.reason for w in run.reports[n].warnings)
    assert not any(run.reports[n].warnings for n in range(11, 19))
