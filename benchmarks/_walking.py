"""The OpenSense walking trial for the benchmarks: our recording, our pipeline, OpenSense's angles.

One place for what ``kinematics_vs_opensense.py`` and ``validate_walking.py`` share:
reading the Xsens MT export with ergocap's reader, the static N-pose window at the
standing start, the calibration + kinematics calls, and the OpenSense reference table.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from _common import WALKING, WALKING_SUIT, read_mot

#: The subject stands still in the N-pose for the first ~5 s (OpenSense's angles move by
#: < 1° until 4.5 s; the pelvis heading starts turning at ~5.5 s). OpenSense calibrates
#: on frame 0 alone; we average the first two seconds.
STATIC_WINDOW_S = (0.0, 2.0)

#: OpenSense coordinate -> our angle column, with the sign that maps theirs onto ours.
#: All +1, by the Rajagopal 2015 model's definitions (hip_flexion about the pelvis z =
#: right axis, positive for the thigh forward; knee_angle range 0..120° = flexion
#: positive, clamped at 0; ankle_angle positive for dorsiflexion, range -40..+30°), the
#: left coordinates being mirrored in the model. ``validate_walking.py`` checks each
#: sign against the data (the correlation of theirs and ours must be positive).
OPENSENSE_TO_OURS: dict[str, tuple[str, float]] = {
    "hip_flexion_r": ("right_hip_flexion_deg", 1.0),
    "knee_angle_r": ("right_knee_flexion_deg", 1.0),
    "ankle_angle_r": ("right_ankle_flexion_deg", 1.0),
    "hip_flexion_l": ("left_hip_flexion_deg", 1.0),
    "knee_angle_l": ("left_knee_flexion_deg", 1.0),
    "ankle_angle_l": ("left_ankle_flexion_deg", 1.0),
}


def load_recording(data: Path = WALKING):
    """The 8-IMU walking trial as a :class:`ergocap.io.Recording`, read by ``ergocap.io.read_trial``.

    The 8 files start at the same packet counter (472) and differ in length; the reader
    aligns them on the common range, 2432 samples, as OpenSense's peer script does.
    """
    from ergocap.io import read_trial

    rec = read_trial(data / "xsens_mt_export")
    rec.source.setdefault("reader", "ergocap.io.read_trial")
    return rec


def load_suit():
    from ergocap.io import load_suit as _load

    return _load(WALKING_SUIT)


@dataclass
class OpenSenseAngles:
    time_s: np.ndarray
    columns: dict[str, np.ndarray]  # degrees


def load_opensense(path: Path | None = None) -> OpenSenseAngles:
    """OpenSense's joint angles (``opensense_reference/ik_full.mot`` unless given), in degrees."""
    path = path or WALKING / "opensense_reference" / "ik_full.mot"
    t, cols, in_deg = read_mot(path)
    if not in_deg:
        cols = {k: np.degrees(v) if not k.endswith(("_tx", "_ty", "_tz")) else v for k, v in cols.items()}
    return OpenSenseAngles(t, cols)


def run_pipeline(recording, suit, static_window_s: tuple[float, float] = STATIC_WINDOW_S) -> dict[str, Any]:
    """Our static N-pose calibration on the standing start, then batch kinematics of the whole trial.

    Returns a dict with ``body``, ``calibration``, ``result`` (KinematicsResult).
    """
    from ergocap.body.model import build_body_model
    from ergocap.calibration import calibrate
    from ergocap.kinematics import compute_kinematics

    body = build_body_model(list(suit.segments), **_subject_kwargs(suit))
    static = recording.window(*static_window_s)
    cal = calibrate(suit, {"npose": static}, body=body)
    res = compute_kinematics(recording, suit, cal, body)
    return {"body": body, "calibration": cal, "result": res}


#: The heading stage on the lower body: the MTw exports carry no magnetometer, so the
#: evidence is the knee hinge and the 2-DoF ankle (axes from the N-pose calibration); the
#: MT Manager fusion frames are taken as common otherwise (``unresolved = "raw"``, 5° prior).
HEADING = {"method": "constraints", "reference": "pelvis", "unresolved": "raw"}


def run_heading(recording, suit, base: dict[str, Any], static_window_s: tuple[float, float] = STATIC_WINDOW_S) -> dict[str, Any]:
    """The heading stage (constraints, axes from the plain calibration) over the whole take,
    then the same static calibration on the corrected take (the calibration is only valid
    in the frame of its data: ergocap.calibration.domain) and batch kinematics."""
    from ergocap.calibration import HeadingSpec, calibrate
    from ergocap.heading import HeadingConfig, estimate_headings
    from ergocap.heading.constraints import JointConstraints, joint_constraints
    from ergocap.kinematics import compute_kinematics

    cfg = HeadingConfig.from_table(HEADING)
    axes = joint_constraints(base["calibration"], list(suit.segments))
    hr = estimate_headings(recording, suit, cfg, constraints=JointConstraints(axes))
    cal = calibrate(suit, {"npose": hr.recording.window(*static_window_s)}, body=base["body"],
                    heading=HeadingSpec(cfg.method, {"config": cfg.to_dict()}))
    res = compute_kinematics(hr.recording, suit, cal, base["body"])
    return {"result": res, "heading": hr, "joints": [f"{a.joint} ({a.parent} → {a.child}, {a.kind})" for a in axes]}


def _subject_kwargs(suit) -> dict[str, Any]:
    s = suit.subject or {}
    out: dict[str, Any] = {}
    if "height_m" in s:
        out["height_m"] = float(s["height_m"])
    if "model" in s:
        out["model"] = str(s["model"])
    if "lengths_m" in s:
        out["lengths_m"] = dict(s["lengths_m"])
    return out
