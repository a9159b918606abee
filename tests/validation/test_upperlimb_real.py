"""The upper-limb validation on the real shared data (skipped when ../shared/data is absent).

Floors (RMSE after removing the mean offset, on the single-joint trial of each DOF, best
of ergocap's calibration variants): shoulder flexion and abduction ≤ 8°, elbow flexion
≤ 5°, elbow pronation ≤ 12°, wrist flexion and deviation ≤ 8°. Wrist deviation meets
its floor once every IMU is re-fused into one magnetic-north frame
(``heading_alignment = "vqf9d"``, ``ergocap.calibration.align_headings``); wrist
flexion does not on this data, and ``docs/validation.md`` ("Why the wrist floors are
missed") gives the evidence, so that test is marked xfail with that reason.
"""

import numpy as np
import pytest

from ergocap.body.model import build_body_model
from dataclasses import replace

from ergocap.calibration import align_headings, calibrate
from ergocap.kinematics import compute_kinematics
from ergocap.rotations import angle, conjugate, markley_mean, multiply
from ergocap.validation.upperlimb import (
    SINGLE_JOINT_TRIAL,
    evaluate_trial,
    load_trial,
    suit,
    trial_lag,
)

from ..conftest import shared_data_dir

pytestmark = pytest.mark.shared_data

FLOORS_DEG = {
    "right_shoulder_flexion": 8.0, "right_shoulder_abduction": 8.0, "right_elbow_flexion": 5.0,
    "right_elbow_pronation": 12.0, "right_wrist_flexion": 8.0, "right_wrist_deviation": 8.0,
}
WRIST_FLEXION_REASON = (
    "the hand IMU disagrees with its own marker triad by 7° RMS (peaks 20-45° at the reversals) in trial 16: "
    "best 9.9° after re-fusing every IMU into one heading (VQF 9D), 8.4° with the headings taken from the "
    "markers, 10.8° for the optical oracle calibration; see docs/validation.md"
)


@pytest.fixture(scope="module")
def root():
    d = shared_data_dir() / "upperlimb_imu_optical"
    if not d.is_dir():
        pytest.skip(f"{d} not found")
    return d


@pytest.fixture(scope="module")
def trials(root):
    return {n: load_trial(root, n) for n in (1, 2, 3, 4, 5, 11, 12, 13, 14, 16, 17)}


@pytest.fixture(scope="module")
def results(trials):
    s_default, s_plain = suit(), suit(vcs_heading=None)
    body = build_body_model(list(s_plain.segments), height_m=1.75)
    npose = {"npose": trials[1].imu.window(0.0, 1.0)}
    f = {"elbow_flexion": trials[2].imu, "elbow_pronation": trials[3].imu,
         "wrist_flexion": trials[4].imu, "wrist_deviation": trials[5].imu}
    # Table 5 variants in the DOTs' own frames (heading method "none"); the example suit's
    # default heading stage is validated in tests/heading/test_upperlimb_real.py.
    raw = {"heading": "none"}
    cals = {
        "N": calibrate(s_plain, npose, **raw),
        "Elbow": calibrate(s_default, npose, {k: f[k] for k in ("elbow_flexion", "elbow_pronation")}, **raw),
        "Wrist": calibrate(s_plain, npose, {k: f[k] for k in ("wrist_flexion", "wrist_deviation")}, **raw),
        "Functional": calibrate(s_default, npose, f, **raw),
    }
    # ergocap's heading alignment: every take re-fused from raw acc/gyr/mag (VQF 9D).
    al = {n: replace(t, imu=align_headings(t.imu, "vqf9d")[0]) for n, t in trials.items()}
    npose_al = {"npose": al[1].imu.window(0.0, 1.0)}
    wrist_al = {"wrist_flexion": al[4].imu, "wrist_deviation": al[5].imu}
    al9 = {"heading": "vqf9d_offline"}  # what align_headings(..., "vqf9d") made: the offline filter's frame
    cals_al = {"N ⊕ VQF 9D": calibrate(s_plain, npose_al, **al9), "Wrist ⊕ VQF 9D": calibrate(s_plain, npose_al, wrist_al, **al9)}

    def fn(cal):
        def run(rec):
            k = compute_kinematics(rec, s_plain, cal, body)
            return k.time_s, {n: k.angles_rad[:, i] for i, n in enumerate(k.angle_names)}
        return run

    fns = {v: fn(c) for v, c in cals.items()}
    for v, c in cals_al.items():
        fns[v] = (lambda run: lambda rec: run(align_headings(rec, "vqf9d")[0]))(fn(c))
    return {n: evaluate_trial(trials[n], fns) for n in sorted(set(SINGLE_JOINT_TRIAL.values()))}


def test_npose_optical_frames_are_nearly_parallel_except_humeral_rotation(trials):
    seg = trials[1].optical
    mean = {k: markley_mean(q) for k, q in seg.q_GCS_BCS.items()}
    between = lambda a, b: np.degrees(angle(multiply(conjugate(mean[a]), mean[b])))  # noqa: E731
    assert between("chest", "right_forearm") < 15
    assert between("chest", "right_hand") < 20
    # The humerus is off by a turn about its long axis (internal rotation of the relaxed arm),
    # not by an axis permutation (which would be 90° or 180°).
    a = trials[1].optical_angles_rad
    assert 30 < np.degrees(np.nanmean(a["right_shoulder_rotation"])) < 60
    assert abs(np.degrees(np.nanmean(a["right_shoulder_abduction"]))) < 15
    assert abs(np.degrees(np.nanmean(a["right_shoulder_flexion"]))) < 20
    assert between("chest", "right_upper_arm") < 60


@pytest.mark.parametrize("n", [11, 12, 13, 14, 16, 17])
def test_real_alignment_is_consistent_across_segments(trials, n):
    from ergocap.validation.align import align_by_angular_speed
    from ergocap.validation.upperlimb import sensor_column

    tr = trials[n]
    e = trial_lag(tr)
    assert e.correlation > 0.75
    assert e.correlation - e.second_peak > 0.2
    per = [align_by_angular_speed(tr.imu.time_s, tr.imu.quat[:, sensor_column(tr.imu, s)], tr.optical.time_s,
                                  tr.optical.segment(s.split("_", 1)[1])).lag_s
           for s in ("right_upper_arm", "right_forearm", "right_hand")]
    assert max(per) - min(per) < 0.06
    assert abs(e.lag_s) < 3.0


@pytest.mark.parametrize(
    "dof",
    [
        "right_shoulder_flexion",
        "right_shoulder_abduction",
        "right_elbow_flexion",
        "right_elbow_pronation",
        pytest.param("right_wrist_flexion", marks=pytest.mark.xfail(reason=WRIST_FLEXION_REASON, strict=False)),
        "right_wrist_deviation",
    ],
)
def test_floor_on_the_single_joint_trial(results, dof):
    res = results[SINGLE_JOINT_TRIAL[dof]]
    by_variant = {v: np.degrees(c[dof].rmse_rad) for v, c in res.comparisons.items()}
    best = min(by_variant, key=by_variant.get)
    assert by_variant[best] <= FLOORS_DEG[dof], f"{dof}: {by_variant}"


def test_heading_alignment_is_what_meets_the_wrist_deviation_floor(results):
    res = results[SINGLE_JOINT_TRIAL["right_wrist_deviation"]].comparisons
    dev = {v: np.degrees(c["right_wrist_deviation"].rmse_rad) for v, c in res.items()}
    assert dev["Wrist ⊕ VQF 9D"] <= 8.0
    assert min(dev[v] for v in ("N", "Elbow", "Wrist", "Functional")) > 8.0  # the DOT's own headings


def test_heading_alignment_flags_the_trial_with_inconsistent_fields(trials):
    # Trial 05: the sensors' dip angles spread 29°, re-fusion leaves 50-120° of heading error there.
    assert not align_headings(trials[5].imu)[1].consistent
    assert align_headings(trials[17].imu)[1].consistent
