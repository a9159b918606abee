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
    """The 8-IMU walking trial as a :class:`ergocap.io.Recording`.

    With ergocap's Xsens MT reader (``ergocap.io.read_trial``) when it is there; until it
    lands, with :func:`_read_xsens_fallback` (``source["reader"]`` tells which was used).
    """
    try:
        from ergocap.io import read_trial  # the reader of src/ergocap/io
    except ImportError:
        rec = _read_xsens_fallback(data / "xsens_mt_export")
        rec.source["reader"] = "benchmarks._walking._read_xsens_fallback"
        return rec
    rec = read_trial(data / "xsens_mt_export")
    rec.source.setdefault("reader", "ergocap.io.read_trial")
    return rec


def _read_xsens_fallback(folder: Path):
    """Stop-gap MT Manager text reader: ``Mat[i][j]`` columns = ``R_ECS_TRF``, common packet range.

    Only for this trial, and only until ``ergocap.io.read_trial`` exists. Sensors are
    cut to the packet counters they all have (they all start at 472; lengths differ).
    """
    from ergocap.io import Recording
    from ergocap.rotations import from_matrix

    per = {}
    for f in sorted(Path(folder).glob("*.txt")):
        lines = f.read_text().splitlines()
        h = next(i for i, ln in enumerate(lines) if not ln.startswith("//"))
        cols = lines[h].split("\t")
        rows = [ln.split("\t") for ln in lines[h + 1:] if ln.strip()]
        pick = lambda names: np.array([[float(r[cols.index(n)]) for n in names] for r in rows])  # noqa: E731
        pc = np.array([int(r[cols.index("PacketCounter")]) for r in rows])
        mat = pick([f"Mat[{i}][{j}]" for i in (1, 2, 3) for j in (1, 2, 3)]).reshape(-1, 3, 3)
        acc = pick(["Acc_X", "Acc_Y", "Acc_Z"])
        per[f.stem.split("_")[-1]] = (f, pc, from_matrix(mat), acc)
    lo = max(v[1][0] for v in per.values())
    hi = min(v[1][-1] for v in per.values())
    n = hi - lo + 1
    ids = tuple(per)
    quat = np.full((n, len(ids), 4), np.nan)
    acc = np.full((n, len(ids), 3), np.nan)
    for j, (f, pc, q, a) in enumerate(per.values()):
        m = (pc >= lo) & (pc <= hi)
        quat[pc[m] - lo, j], acc[pc[m] - lo, j] = q[m], a[m]
    return Recording(time_s=np.arange(n) / 100.0, sensor_ids=ids, quat=quat, rate_hz=100.0, acc=acc,
                     packet_counter=np.arange(lo, hi + 1), source={"format": "xsens_mt", "ecs": "ENU",
                     "files": [str(v[0]) for v in per.values()]})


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
