"""The thesis's section 2.3 experiment on ``upperlimb_imu_optical``: IMU joint angles after
each calibration variant against optical joint angles.

Data (``../shared/data/upperlimb_imu_optical``, MIT, alexbonf/Biomechanics-joint-angle-
analysis): one subject, right arm, 4 Movella DOT IMUs (``1TRK`` sternum, ``3RUA`` upper
arm, ``4RLA`` forearm, ``5RHA`` hand; ENU fusion frame, 120 Hz) and Vicon markers (.c3d,
120 Hz). The two systems are not synchronised; every trial is aligned with
:func:`ergocap.validation.align.align_by_angular_speed`.

Suit facts (evidence in ``docs/validation.md``): the chest IMU's +z axis points
anteriorly (and 35° up): at rest in the N-pose its accelerometer reads
(8.05, 0.64, 5.60) m/s² — up is +x tilted towards +z — and the ST marker triad mounted
with it on the sternum has its plane normal 36° above the anterior horizontal.
"""

from __future__ import annotations

import glob
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from ..io.recording import InputError, MarkerRecording, Recording
from ..io.suit import Suit
from ..io import load_suit, read_c3d, read_trial
from .align import LagEstimate, align_by_angular_speed
from .compare import AngleComparison, compare_angles
from .optical import OpticalSegments, optical_joint_angles, segment_orientations

__all__ = [
    "TRIALS",
    "SENSORS",
    "TABLE6_COLUMNS",
    "SINGLE_JOINT_TRIAL",
    "suit",
    "SUIT_FILE",
    "Trial",
    "load_trial",
    "TrialResult",
    "evaluate_trial",
]

Array = NDArray[np.float64]

#: Trial number → folder name.
TRIALS: dict[int, str] = {
    1: "01_N_cali", 2: "02_eFlexCali", 3: "03_eProCali", 4: "04_wFlexCali", 5: "05_wDevCali",
    6: "06_eFlexCali", 7: "07_sFlexCali", 8: "08_sAbdCali", 9: "09_sEleCali", 10: "10_sProCali",
    11: "11_elbowFlexion", 12: "12_elbowProtation", 13: "13_shoulderFlexion", 14: "14_shoulderAbduction",
    15: "15_shoulderRotation", 16: "16_wristFlexion", 17: "17_wristDeviation", 18: "18_drinking",
}

#: Sensor file prefixes and the segments they sit on.
SENSORS: dict[str, str] = {"chest": "1TRK", "right_upper_arm": "3RUA", "right_forearm": "4RLA", "right_hand": "5RHA"}

#: The thesis's Table 6 columns (its "wrist abduction" is radial/ulnar deviation).
TABLE6_COLUMNS: tuple[str, ...] = (
    "right_shoulder_flexion", "right_shoulder_abduction", "right_elbow_flexion",
    "right_elbow_pronation", "right_wrist_flexion", "right_wrist_deviation",
)

#: The single-joint trial that evaluates each Table 6 column.
SINGLE_JOINT_TRIAL: dict[str, int] = {
    "right_shoulder_flexion": 13, "right_shoulder_abduction": 14, "right_elbow_flexion": 11,
    "right_elbow_pronation": 12, "right_wrist_flexion": 16, "right_wrist_deviation": 17,
}


#: The suit file of the bundled example (``examples/upperlimb_imu_optical/suit.toml``).
SUIT_FILE = Path(__file__).resolve().parents[3] / "examples" / "upperlimb_imu_optical" / "suit.toml"


def suit(path: str | os.PathLike[str] | None = None, vcs_heading: str | None | bool = True) -> Suit:
    """The 4-IMU right-arm suit of this data set.

    Parameters
    ----------
    path : path-like, optional
        Suit file; :data:`SUIT_FILE` by default, or, if that is absent (an installed
        package), the same content built in code.
    vcs_heading : str, None or True
        ``True`` keeps the file's ``[vcs] heading``; ``None`` drops it (VCS heading from
        the chest IMU's forward axis only); a movement name replaces it.

    Returns
    -------
    Suit
    """
    p = Path(path) if path is not None else SUIT_FILE
    if p.is_file():
        s = load_suit(p)
    else:
        s = Suit(
            name="upperlimb_imu_optical", segments={seg: f"{pre}_*" for seg, pre in SENSORS.items()}, ecs="ENU",
            vcs_segment="chest", vcs_forward_axis=np.array([0.0, 0.0, 1.0]), format="movella_dot",
            vcs_heading="elbow_flexion",
        )
    if vcs_heading is not True:
        s = replace(s, vcs_heading=vcs_heading)
    return s


@dataclass
class Trial:
    """One trial: IMU take, marker take and the optical segment orientations."""

    number: int
    name: str
    imu: Recording
    markers: MarkerRecording
    optical: OpticalSegments
    optical_angles_rad: dict[str, Array] = field(default_factory=dict)


def load_trial(root: str | os.PathLike[str], number: int) -> Trial:
    """Read one trial of ``upperlimb_imu_optical``.

    Parameters
    ----------
    root : path-like
        The data set folder (holding ``trials/``).
    number : int
        Trial number (key of :data:`TRIALS`).

    Returns
    -------
    Trial
    """
    folder = Path(root) / "trials" / TRIALS[number]
    if not folder.is_dir():
        raise InputError(f"trial folder {folder} does not exist")
    imu = read_trial(folder)
    c3d = sorted(glob.glob(str(folder / "*.c3d")))
    if not c3d:
        raise InputError(f"{folder}: no .c3d file")
    markers = read_c3d(c3d[0])
    optical = segment_orientations(markers, "right")
    return Trial(number, TRIALS[number], imu, markers, optical, optical_angles(optical))


def optical_angles(optical: OpticalSegments) -> dict[str, Array]:
    """Optical joint angles (radians) keyed like the IMU side."""
    return optical_joint_angles(optical)


@dataclass
class TrialResult:
    """Comparison of one trial for every calibration variant.

    Attributes
    ----------
    number : int
    lag : LagEstimate
        From the angular speed of upper arm, forearm and hand (calibration-free).
    comparisons : dict of str to dict of str to AngleComparison
        ``variant → dof → comparison``.
    """

    number: int
    lag: LagEstimate
    comparisons: dict[str, dict[str, AngleComparison]]


def sensor_column(recording: Recording, segment: str) -> int:
    """Column of the IMU on ``segment`` (matched by the file-name prefix of :data:`SENSORS`)."""
    files = recording.source.get("files") or []
    for j, f in enumerate(files):
        if Path(str(f)).name.startswith(SENSORS[segment] + "_"):
            return j
    raise InputError(f"no {SENSORS[segment]}_* sensor file for {segment} in {files}")


def trial_lag(trial: Trial) -> LagEstimate:
    """Lag of a trial from the angular speeds of the three arm segments."""
    cols = [sensor_column(trial.imu, s) for s in ("right_upper_arm", "right_forearm", "right_hand")]
    return align_by_angular_speed(
        trial.imu.time_s, [trial.imu.quat[:, j] for j in cols], trial.optical.time_s,
        [trial.optical.segment(k) for k in ("upper_arm", "forearm", "hand")],
    )


def evaluate_trial(
    trial: Trial,
    imu_angles: Mapping[str, Callable[[Recording], tuple[Array, dict[str, Array]]]],
    lag: LagEstimate | None = None,
    trim_s: float = 0.5,
) -> TrialResult:
    """Compare optical angles with the IMU angles of every variant over one trial.

    Parameters
    ----------
    trial : Trial
    imu_angles : mapping of variant name to callable
        ``f(recording) -> (time_s, {dof: angle_rad})``, e.g. a closure over
        ``compute_kinematics`` with one calibration.
    lag : LagEstimate, optional
        Computed with :func:`trial_lag` if not given.
    trim_s : float
        Seconds dropped at both ends of the common span.

    Returns
    -------
    TrialResult
    """
    lag = trial_lag(trial) if lag is None else lag
    comps: dict[str, dict[str, AngleComparison]] = {}
    for name, f in imu_angles.items():
        t, ang = f(trial.imu)
        comps[name] = compare_angles(t, ang, trial.optical.time_s, trial.optical_angles_rad, lag.lag_s,
                                     names=[k for k in trial.optical_angles_rad if k in ang], trim_s=trim_s)
    return TrialResult(trial.number, lag, comps)
