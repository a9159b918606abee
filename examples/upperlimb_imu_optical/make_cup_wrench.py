"""Write the synthetic F/T file of the drinking trial: a 0.3 kg cup held in the right hand.

There is no force sensor in this dataset. This script simulates one between the hand and
the cup: the load the cup puts on the hand is ``m (g - a)`` (its weight plus its inertia),
expressed in a sensor frame fixed to the hand (``cup_pose.toml``), sampled at 50 Hz
(not the IMUs' 120 Hz, so that ``ergocap loads`` has to resample it). Regenerate with

    python examples/upperlimb_imu_optical/make_cup_wrench.py CALIBRATION.json

(the calibration from ``run.sh``). The cup is taken as held for the whole trial.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ergocap.body import build_body_model
from ergocap.calibration import BodyCalibration
from ergocap.io import load_suit, read_trial
from ergocap.kinematics import compute_kinematics
from ergocap.loads import read_ft_pose, write_wrench_csv
from scipy.signal import savgol_filter

from ergocap.loads import savgol_window
from ergocap.rotations import conjugate, multiply, rotate

HERE = Path(__file__).resolve().parent
CUP_KG = 0.3
RATE_HZ = 50.0


def main(cal_path: str) -> None:
    suit = load_suit(HERE / "suit.toml")
    cal = BodyCalibration.load(cal_path)
    body = build_body_model(suit.segments, suit.subject.get("height_m", 1.75), suit.subject.get("model", "drillis_contini"))
    rec = read_trial(HERE / "trials" / "18_drinking", format=suit.format)
    kin = compute_kinematics(rec, suit, cal, body)
    mount = read_ft_pose(HERE / "cup_pose.toml").mount("right")
    k = kin.segments.index("right_hand")
    q_hand = kin.q_VCS_BCS[:, k]
    wrist = kin.positions_m[:, kin.point_names.index("right_wrist")]
    p = wrist + rotate(q_hand, mount.position_m)  # the cup (and sensor origin) in VCS
    dt = float(np.median(np.diff(kin.time_s)))
    a = savgol_filter(p, savgol_window(1 / dt, 6.0), 5, deriv=2, delta=dt, axis=0, mode="interp")
    F_V = CUP_KG * (np.array([0.0, 0.0, -9.81]) - a)  # the cup's load on the hand, VCS
    q_VCS_S = multiply(q_hand, mount.q_BCS_S)
    F_S = rotate(conjugate(q_VCS_S), F_V)
    t = np.arange(kin.time_s[0], kin.time_s[-1], 1 / RATE_HZ)
    t = np.append(t, np.ceil(kin.time_s[-1] * 1e4) / 1e4)  # cover the last IMU frame too (4-decimal file)
    # Resample the sensor-frame force to 50 Hz (linear per component is fine at this rate).
    F50 = np.stack([np.interp(t, kin.time_s, F_S[:, j]) for j in range(3)], axis=1)
    w = np.concatenate([F50, np.zeros_like(F50)], axis=1)  # the cup's CoM is at the sensor origin: no moment
    write_wrench_csv(HERE / "cup_wrench.csv", t, w, precision=4)
    print(f"wrote {HERE / 'cup_wrench.csv'}: {t.size} samples at {RATE_HZ:g} Hz, |F| {np.linalg.norm(F50, axis=1).min():.2f}-"
          f"{np.linalg.norm(F50, axis=1).max():.2f} N")


if __name__ == "__main__":
    main(sys.argv[1])
