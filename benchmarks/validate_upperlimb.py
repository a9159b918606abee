"""Validate ergocap's upper-limb calibration and joint angles against optical motion capture.

The thesis's section 2.3 experiment (Table 6) on ``../shared/data/upperlimb_imu_optical``:
calibrate the 4-IMU right arm from the N-pose (trial 01) and the functional trials
(02 elbow flexion, 03 elbow pronation, 04 wrist flexion, 05 wrist deviation) with
``ergocap.calibration.calibrate``, compute joint angles with
``ergocap.kinematics.compute_kinematics`` for trials 11-18, and compare them with joint
angles from ISB segment frames built from the markers (``ergocap.validation.optical``),
after aligning the unsynchronised clocks (``ergocap.validation.align``). The figure is
the RMSE after removing the mean offset (``ergocap.validation.compare``).

Run from the repository root::

    python benchmarks/validate_upperlimb.py

It rewrites the generated sections of ``docs/validation.md`` (between
``<!-- BEGIN generated:... -->`` / ``<!-- END generated:... -->`` markers) and the
figures ``docs/img/validation_*.png``. ``--no-write`` only prints.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("ERGOCAP_SHARED", REPO.parent / "shared")) / "data" / "upperlimb_imu_optical"
DOC = REPO / "docs" / "validation.md"
IMG = REPO / "docs" / "img"

from ergocap.body.model import build_body_model  # noqa: E402
from ergocap.calibration import align_headings, calibrate  # noqa: E402
from ergocap.kinematics import compute_kinematics  # noqa: E402
from ergocap.rotations import as_matrix, conjugate, from_axis_angle, markley_mean, multiply, rotate  # noqa: E402
from ergocap.validation.align import align_by_angular_speed  # noqa: E402
from ergocap.validation.compare import compare_angles, on_optical_clock  # noqa: E402
from ergocap.validation.diagnostics import (  # noqa: E402
    earth_frames,
    hand_eye,
    heading_and_tilt,
    quaternions_on_optical_clock,
)
from ergocap.validation.optical import OpticalSegments, neutral_pose_report, optical_joint_angles  # noqa: E402
from ergocap.validation.upperlimb import (  # noqa: E402
    SINGLE_JOINT_TRIAL,
    TABLE6_COLUMNS,
    load_trial,
    sensor_column,
    suit,
    trial_lag,
)

from _heading_eval import KIND, SEGMENTS  # noqa: E402  (one definition of the suit's segments)

EVAL_TRIALS = tuple(range(11, 19))
CAL_TRIALS = (1, 2, 3, 4, 5)
#: Functional trial per movement. Trial 06 is named eFlexCali but its optical record
#: shows 39° of shoulder rotation and only 24° of elbow flexion; 02 is the elbow flexion
#: (80° forearm range, planarity 0.98 on the IMUs; its optical record is only 2 s long,
#: which does not matter: calibration uses the IMUs only).
FUNCTIONAL = {"elbow_flexion": 2, "elbow_pronation": 3, "wrist_flexion": 4, "wrist_deviation": 5}
NPOSE_WINDOW_S = (0.0, 1.0)  # as examples/upperlimb_imu_optical/run.sh
#: Floors of the brief (degrees) and the thesis's best right-side value in Table 6.
FLOOR_DEG = {"right_shoulder_flexion": 8.0, "right_shoulder_abduction": 8.0, "right_elbow_flexion": 5.0,
             "right_elbow_pronation": 12.0, "right_wrist_flexion": 8.0, "right_wrist_deviation": 8.0}
THESIS_RIGHT = {  # Table 6, "RMSE Right"
    "T": (5.39, 7.58, 21.82, 19.41, 6.51, 5.24),
    "N": (30.28, 6.48, 4.86, 20.50, 5.77, 11.58),
    "C": (6.27, 6.20, 9.64, 21.11, 6.38, 9.04),
    "Mean Static": (11.54, 6.42, 1.91, 20.29, 7.06, 8.87),
    "Elbow": (5.67, 7.49, 16.20, 19.51, 7.36, 5.42),
    "Wrist": (5.39, 7.58, 21.82, 19.41, 6.43, 5.90),
    "Functional 1": (11.54, 6.42, 2.57, 19.92, 6.75, 8.67),
}
SHORT = {"right_shoulder_flexion": "sh. flex", "right_shoulder_abduction": "sh. abd", "right_shoulder_rotation": "sh. rot",
         "right_elbow_flexion": "el. flex", "right_elbow_pronation": "el. pron", "right_wrist_flexion": "wr. flex",
         "right_wrist_deviation": "wr. dev"}
ALL_DOFS = ("right_shoulder_flexion", "right_shoulder_abduction", "right_shoulder_rotation", "right_elbow_flexion",
            "right_elbow_pronation", "right_wrist_flexion", "right_wrist_deviation")


def deg(x: float) -> float:
    return float(np.degrees(x))


def md_table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


# --------------------------------------------------------------------------------------
# Calibration variants (the thesis's Table 5 rows that this data set supports)
# --------------------------------------------------------------------------------------

def calibrations(trials: dict, suit_default, suit_plain) -> dict[str, tuple[object, str]]:
    """Variant name -> (BodyCalibration, description)."""
    w0, w1 = NPOSE_WINDOW_S
    npose = {"npose": trials[1].imu.window(w0, w1)}
    f = {k: trials[n].imu for k, n in FUNCTIONAL.items()}
    elbow = {k: f[k] for k in ("elbow_flexion", "elbow_pronation")}
    wrist = {k: f[k] for k in ("wrist_flexion", "wrist_deviation")}
    return {
        "N": (calibrate(suit_plain, npose), "N-pose only; VCS heading from the chest IMU's +z"),
        "Elbow": (calibrate(suit_default, npose, elbow), "N-pose + elbow flexion (02) and pronation (03)"),
        "Wrist": (calibrate(suit_plain, npose, wrist), "N-pose + wrist flexion (04) and deviation (05)"),
        "Functional": (calibrate(suit_default, npose, f), "N-pose + elbow + wrist (ergocap's default procedure)"),
        "Elbow, no VCS heading": (calibrate(suit_plain, npose, elbow), "as Elbow, `vcs.heading` unset"),
        "Functional, no VCS heading": (calibrate(suit_plain, npose, f), "as Functional, `vcs.heading` unset"),
    }


def imu_angles(cal, s, body, transform=None):
    def run(rec):
        if transform is not None:
            rec = transform(rec)
        k = compute_kinematics(rec, s, cal, body)
        return k.time_s, {n: k.angles_rad[:, i] for i, n in enumerate(k.angle_names)}
    return run


# --------------------------------------------------------------------------------------
# Diagnostics: oracle sensor-to-segment rotations and per-sensor earth-frame headings
# --------------------------------------------------------------------------------------

def imu_on_optical(trial, lag, seg):
    j = sensor_column(trial.imu, seg)
    return quaternions_on_optical_clock(trial.imu.time_s, trial.imu.quat[:, j], trial.optical.time_s, lag.lag_s)


def oracle_X(trial, lag) -> dict:
    """Hand-eye q_TRF_BCS of every segment from one (rich-motion) trial."""
    return {s: hand_eye(imu_on_optical(trial, lag, s), trial.optical.segment(KIND[s]), 1.0 / trial.optical.rate_hz)
            for s in SEGMENTS}


def sensor_headings(trial, lag, X: dict) -> dict[str, tuple[float, float]]:
    """Heading (rad) and tilt (rad) of each sensor's earth frame relative to the chest IMU's."""
    Y = {s: earth_frames(imu_on_optical(trial, lag, s), trial.optical.segment(KIND[s]), X[s].q_TRF_BCS) for s in SEGMENTS}
    out = {}
    for s in SEGMENTS[1:]:
        h, t = heading_and_tilt(multiply(conjugate(Y["chest"]), Y[s]))
        out[s] = (float(h), float(t))
    return out


def heading_fix(headings: dict[str, tuple[float, float]]):
    """A transform that rotates each arm sensor's orientation into the chest IMU's earth frame heading."""
    rz = {s: from_axis_angle([0.0, 0.0, 1.0], h) for s, (h, _) in headings.items()}

    def tf(rec):
        q = rec.quat.copy()
        for s, r in rz.items():
            j = sensor_column(rec, s)
            q[:, j] = multiply(r, q[:, j])
        return replace(rec, quat=q)
    return tf


def oracle_angles(trial, lag, X: dict) -> dict[str, np.ndarray]:
    """Joint angles of IMU orientations mapped through oracle q_TRF_BCS and this trial's earth frames."""
    q = {}
    for s in SEGMENTS:
        A = imu_on_optical(trial, lag, s)
        Y = earth_frames(A, trial.optical.segment(KIND[s]), X[s].q_TRF_BCS)
        q[s] = multiply(multiply(Y, A), X[s].q_TRF_BCS)
    return optical_joint_angles(OpticalSegments(trial.optical.time_s, trial.optical.rate_hz, "right", q))


def triad_normals(trial, lag) -> dict[str, tuple[np.ndarray, float]]:
    """Normal of each marker triad (ST, UA, LA, HA) in its IMU's frame, and the hand-eye RMS."""
    from _heading_eval import triad_orientation

    out = {}
    for cl, s in (("ST", "chest"), ("UA", "right_upper_arm"), ("LA", "right_forearm"), ("HA", "right_hand")):
        h = hand_eye(imu_on_optical(trial, lag, s), triad_orientation(trial, cl), 1.0 / trial.optical.rate_hz)
        out[cl] = (rotate(h.q_TRF_BCS, [0.0, 0.0, 1.0]), h.rms_rad)
    return out


# --------------------------------------------------------------------------------------
# Report sections
# --------------------------------------------------------------------------------------

def section_npose(t1) -> str:
    rep = neutral_pose_report(t1.optical)
    rows = [[k.replace("right_", "").replace("|", " ↔ "), f"{deg(v):.1f}"] for k, v in rep.items()]
    ang = t1.optical_angles_rad
    rows2 = [[SHORT[k], f"{deg(np.nanmean(ang[k])):+.1f}", f"{deg(np.nanstd(ang[k])):.2f}"] for k in ALL_DOFS]
    # Each optical BCS against the lab's subject-aligned frame (lab: x posterior, y right, z up).
    R_lab_subj = np.array([[-1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]])
    rows3 = []
    for s in SEGMENTS:
        R = R_lab_subj.T @ as_matrix(markley_mean(t1.optical.q_GCS_BCS[s]))
        rows3.append([s, "[" + ", ".join(f"{v:+.2f}" for v in R[:, 0]) + "]", "[" + ", ".join(f"{v:+.2f}" for v in R[:, 1]) + "]",
                      "[" + ", ".join(f"{v:+.2f}" for v in R[:, 2]) + "]"])
    return "\n\n".join([
        "Angle between the time-averaged optical BCS of each pair of segments in trial 01 (N-pose, degrees):",
        md_table(["segments", "angle (°)"], rows),
        "Optical joint angles during the N-pose (mean and SD over the 5 s trial, degrees):",
        md_table(["DOF", "mean (°)", "SD (°)"], rows2),
        "Each segment's BCS axes in the subject-aligned lab frame (x anterior = −x_lab, y left = −y_lab, z up); "
        "a wrong ISB→BCS mapping would show as an axis permutation (a ±1 off the diagonal):",
        md_table(["segment", "x_BCS", "y_BCS", "z_BCS"], rows3),
    ])


def lag_scan(trial, lag, seg, half_s=0.06, step_s=0.005) -> tuple[float, float, float]:
    """Shift of the lag that minimises the hand-eye residual of one segment: (best shift s, RMS there, RMS at 0)."""
    out = []
    for d in np.arange(-half_s, half_s + 1e-9, step_s):
        A = quaternions_on_optical_clock(trial.imu.time_s, trial.imu.quat[:, sensor_column(trial.imu, seg)],
                                         trial.optical.time_s, lag.lag_s + d)
        out.append((hand_eye(A, trial.optical.segment(KIND[seg]), 1.0 / trial.optical.rate_hz, iterations=5).rms_rad, d))
    best = min(out)
    zero = min(out, key=lambda x: abs(x[1]))
    return best[1], best[0], zero[0]


def section_lags(lags: dict, per_segment: dict, trials: dict) -> str:
    rows = []
    for n, e in lags.items():
        ps = per_segment[n]
        scan = ""
        if n in EVAL_TRIALS:
            cells = []
            for s in ("right_forearm", "right_hand"):
                d, r, r0 = lag_scan(trials[n], e, s)
                cells.append(f"{int(round(1000 * d)):+d} ms ({np.degrees(r0):.1f}→{np.degrees(r):.1f}°)")
            scan = " / ".join(cells)
        rows.append([f"{n:02d}", f"{e.lag_s:+.3f}", f"{e.correlation:.3f}", f"{e.second_peak:.2f}", f"{e.overlap_s:.1f}",
                     " / ".join(f"{p.lag_s:+.3f}" for p in ps), f"{1000 * (max(p.lag_s for p in ps) - min(p.lag_s for p in ps)):.0f}",
                     scan or "—"])
    return md_table(["trial", "lag (s)", "peak r", "2nd peak r", "overlap (s)", "upper arm / forearm / hand (s)", "spread (ms)",
                     "best shift by orientation residual: forearm / hand"], rows)


def section_calibration(cals: dict) -> str:
    rows = []
    for v, (cal, desc) in cals.items():
        parts = []
        for s in SEGMENTS[1:]:
            sc = cal.segments[s]
            q = sc.quality
            mv = [k for k in ("elbow_flexion", "elbow_pronation", "wrist_flexion", "wrist_deviation") if isinstance(q.get(k), dict)]
            if mv:
                parts.append(f"{s.replace('right_', '')}: " + ", ".join(
                    f"{k} p={q[k].get('planarity', float('nan')):.2f} Δ={q[k].get('axis_vs_static_deg', float('nan')):.0f}°" for k in mv)
                    + (f", change {q['change_deg']:.0f}°" if "change_deg" in q else ""))
        hc = cal.vcs.get("quality", {}).get("heading_correction_deg")
        rows.append([v, desc, "—" if hc is None else f"{hc:+.1f}", "; ".join(parts) or "—"])
    return md_table(["variant", "procedure", "VCS heading corr. (°)", "functional axes (planarity p, angle to static Δ)"], rows)


def section_table6(res: dict, variants: list[str]) -> tuple[str, dict]:
    best = {}
    rows = []
    for v in variants:
        r = [v]
        for c in TABLE6_COLUMNS:
            x = deg(res[(SINGLE_JOINT_TRIAL[c], v)][c].rmse_rad)
            r.append(f"{x:.2f}")
            best.setdefault(c, (np.inf, ""))
            if x < best[c][0]:
                best[c] = (x, v)
        rows.append(r)
    rows.append(["**floor**"] + [f"≤ {FLOOR_DEG[c]:.0f}" for c in TABLE6_COLUMNS])
    rows.append(["**best here**"] + [f"{best[c][0]:.2f} ({best[c][1]}) {'✓' if best[c][0] <= FLOOR_DEG[c] else '✗'}"
                                     for c in TABLE6_COLUMNS])
    rows.append(["thesis best (right)"] + [f"{min(t[i] for t in THESIS_RIGHT.values()):.2f}" for i in range(6)])
    rows.append(["thesis N (right)"] + [f"{t:.2f}" for t in THESIS_RIGHT["N"]])
    header = ["variant"] + [f"{SHORT[c]} (trial {SINGLE_JOINT_TRIAL[c]})" for c in TABLE6_COLUMNS]
    return md_table(header, rows), best


def section_pertrial(res: dict, variants: list[str], lags: dict) -> str:
    blocks = []
    for n in EVAL_TRIALS:
        rows = []
        for v in variants:
            c = res[(n, v)]
            rows.append([v] + [f"{deg(c[d].rmse_rad):.2f}" if d in c else "—" for d in ALL_DOFS])
        opt = res[(n, "_optical")]
        rows.append(["*optical range (5-95 %)*"] + [f"*{deg(opt[d]):.0f}*" for d in ALL_DOFS])
        blocks.append(f"**Trial {n}** (lag {lags[n].lag_s:+.3f} s, r = {lags[n].correlation:.3f})\n\n"
                      + md_table(["variant"] + [SHORT[d] for d in ALL_DOFS], rows))
    return "\n\n".join(blocks)


def replace_section(text: str, name: str, body: str) -> str:
    begin, end = f"<!-- BEGIN generated:{name} -->", f"<!-- END generated:{name} -->"
    block = f"{begin}\n{body.strip()}\n{end}"
    if begin in text and end in text:
        return re.sub(re.escape(begin) + r".*?" + re.escape(end), lambda _: block, text, flags=re.S)
    return text.rstrip() + f"\n\n{block}\n"


# --------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------

def plot_wrist(trials, lags, fns, oracle, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(10, 11), sharex=False)
    panels = [(16, "right_wrist_flexion"), (16, "right_wrist_deviation"), (17, "right_wrist_deviation"), (17, "right_wrist_flexion")]
    for ax, (n, d) in zip(axes, panels):
        tr, lag = trials[n], lags[n]
        t = tr.optical.time_s
        o = tr.optical_angles_rad[d]
        ax.plot(t, np.degrees(o - np.nanmean(o)), "k", lw=2, label="optical (ISB markers)")
        for v, style in (("N", "C0-"), ("Wrist", "C1-"), ("Functional", "C2-"), ("N ⊕ optical headings", "C3--")):
            ti, a = fns[v](tr.imu)
            y = on_optical_clock(ti, a[d], t, lag.lag_s)
            ax.plot(t, np.degrees(y - np.nanmean(y)), style, lw=1, label=f"IMU {v}")
        y = oracle[n][d]
        ax.plot(t, np.degrees(y - np.nanmean(y)), "C4:", lw=1.5, label="IMU oracle (optical q_TRF_BCS + headings)")
        ax.set_title(f"trial {n} ({tr.name}): {d.replace('right_', '')}, mean removed")
        ax.set_ylabel("deg")
    axes[0].legend(fontsize=7, ncol=3)
    axes[-1].set_xlabel("optical time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    plt.close(fig)


def plot_headings(headings: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 3.8))
    ns = sorted(headings)
    for s, c in (("right_upper_arm", "C0"), ("right_forearm", "C1"), ("right_hand", "C2")):
        ax.plot(ns, [np.degrees(headings[n][s][0]) for n in ns], "o-", color=c, label=f"{s.replace('right_', '')} ECS heading")
        ax.plot(ns, [np.degrees(headings[n][s][1]) for n in ns], "x:", color=c, label=f"{s.replace('right_', '')} ECS tilt")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("trial")
    ax.set_ylabel("deg, relative to the chest IMU's earth frame")
    ax.set_title("Each arm IMU's fusion earth frame vs the chest IMU's (hand-eye with optical frames)")
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    plt.close(fig)


def plot_residuals(trials, lags, X, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 8))
    for ax, n in zip(axes, (13, 15, 16)):
        tr, lag = trials[n], lags[n]
        for s, c in zip(SEGMENTS, ("C7", "C0", "C1", "C2")):
            A = imu_on_optical(tr, lag, s)
            B = tr.optical.segment(KIND[s])
            h = hand_eye(A, B, 1.0 / tr.optical.rate_hz)
            ax.plot(tr.optical.time_s, np.degrees(h.residual_rad), color=c, lw=1,
                    label=f"{s.replace('right_', '')} (RMS {np.degrees(h.rms_rad):.1f}°)")
        ax.set_title(f"trial {n} ({tr.name}): IMU vs optical orientation after the best constant rotations")
        ax.set_ylabel("deg")
        ax.legend(fontsize=7, ncol=4)
    axes[-1].set_xlabel("optical time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    plt.close(fig)


# --------------------------------------------------------------------------------------

def run(write: bool = True) -> dict:
    if not DATA.is_dir():
        raise SystemExit(f"data set not found: {DATA} (set ERGOCAP_SHARED to the folder holding data/)")
    t0 = time.perf_counter()
    numbers = sorted(set(CAL_TRIALS) | set(EVAL_TRIALS) | {6, 7, 8, 9, 10})
    trials = {n: load_trial(DATA, n) for n in numbers}
    s_file = suit()  # with the example's [heading] stage: the heading sections below
    # The Table 6 variants are defined in the DOTs' own frames (or explicitly re-fused):
    # their calibrations name no heading method of their own.
    s_default, s_plain = replace(s_file, heading={}), replace(suit(vcs_heading=None), heading={})
    body = build_body_model(list(s_plain.segments), height_m=float(s_plain.subject.get("height_m", 1.75)))

    # 1. Time alignment (calibration-free).
    lags, per_seg = {}, {}
    for n, tr in trials.items():
        if n == 2:
            continue  # optical record only 2 s long
        lags[n] = trial_lag(tr)
        per_seg[n] = [align_by_angular_speed(tr.imu.time_s, tr.imu.quat[:, sensor_column(tr.imu, s)], tr.optical.time_s,
                                             tr.optical.segment(KIND[s])) for s in SEGMENTS[1:]]

    # 2. Calibrations and IMU angles.
    cals = calibrations(trials, s_default, s_plain)
    fns = {v: imu_angles(c, s_plain, body) for v, (c, _) in cals.items()}

    # 2b. The same calibrations and angles after ergocap's heading alignment: every
    #     sensor's raw acc/gyr/mag re-fused with VQF 9D (suit `heading_alignment = "vqf9d"`).
    aligned = {n: replace(tr, imu=align_headings(tr.imu, "vqf9d")[0]) for n, tr in trials.items()}
    align_q = {n: tr.imu.source["heading_alignment"] for n, tr in aligned.items()}
    cals_vqf = calibrations(aligned, s_default, s_plain)
    vqf_variants = [f"{v} ⊕ VQF 9D" for v in ("N", "Wrist", "Functional")]
    for v in ("N", "Wrist", "Functional"):
        fns[f"{v} ⊕ VQF 9D"] = imu_angles(cals_vqf[v][0], s_plain, body, lambda rec: align_headings(rec, "vqf9d")[0])

    # 3. Diagnostics: oracle frames from the drinking trial (richest motion), headings per trial.
    X18 = oracle_X(trials[18], lags[18])
    X15 = oracle_X(trials[15], lags[15])
    headings = {n: sensor_headings(trials[n], lags[n], X18) for n in lags}
    X18v = oracle_X(aligned[18], lags[18])
    headings_vqf = {n: sensor_headings(aligned[n], lags[n], X18v) for n in lags}
    # Calibrations redone with every arm IMU turned into the chest IMU's heading (per trial, from optics).
    w0, w1 = NPOSE_WINDOW_S
    fix = {n: heading_fix(headings[n]) for n in headings}
    h01 = fix[1]
    npose_fixed = {"npose": h01(trials[1].imu).window(w0, w1)}
    # Trial 02 has no usable optical record: use the mean heading of the calibration trials 01, 03-05.
    mean_h = {s: (float(np.angle(np.mean([np.exp(1j * headings[n][s][0]) for n in (1, 3, 4, 5)]))), 0.0) for s in SEGMENTS[1:]}
    fix[2] = heading_fix(mean_h)
    ffixed = {k: fix[n](trials[n].imu) for k, n in FUNCTIONAL.items()}
    diag_cals = {
        "N ⊕ optical headings": calibrate(s_plain, npose_fixed),
        "Wrist ⊕ optical headings": calibrate(s_plain, npose_fixed, {k: ffixed[k] for k in ("wrist_flexion", "wrist_deviation")}),
        "Functional ⊕ optical headings": calibrate(s_plain, npose_fixed, ffixed),
    }

    res: dict = {}
    oracle: dict = {}
    for n in EVAL_TRIALS:
        tr, lag = trials[n], lags[n]
        for v, f in fns.items():
            t, a = f(tr.imu)
            res[(n, v)] = compare_angles(t, a, tr.optical.time_s, tr.optical_angles_rad, lag.lag_s, names=ALL_DOFS, trim_s=0.5)
        for v, c in diag_cals.items():
            f = imu_angles(c, s_plain, body, fix[n])
            fns[v] = f
            t, a = f(tr.imu)
            res[(n, v)] = compare_angles(t, a, tr.optical.time_s, tr.optical_angles_rad, lag.lag_s, names=ALL_DOFS, trim_s=0.5)
        Xn = X15 if n == 18 else X18  # never the trial's own oracle
        oracle[n] = oracle_angles(tr, lag, Xn)
        res[(n, "Oracle (optical q_TRF_BCS + headings)")] = compare_angles(
            tr.optical.time_s, oracle[n], tr.optical.time_s, tr.optical_angles_rad, 0.0, names=ALL_DOFS, trim_s=0.5)
        res[(n, "_optical")] = {d: float(np.subtract(*np.nanpercentile(tr.optical_angles_rad[d], [95, 5]))) for d in ALL_DOFS}

    main_variants = ["N", "Elbow", "Wrist", "Functional"] + vqf_variants
    extra_variants = ["Elbow, no VCS heading", "Functional, no VCS heading"]
    diag_variants = list(diag_cals) + ["Oracle (optical q_TRF_BCS + headings)"]
    t6, best = section_table6(res, main_variants + extra_variants)
    t6d, _ = section_table6(res, diag_variants)

    # Evidence tables.
    he_rows = []
    for n in [1, 3, 4, 5] + list(EVAL_TRIALS):
        tr, lag = trials[n], lags[n]
        cells = []
        for s in SEGMENTS:
            h = hand_eye(imu_on_optical(tr, lag, s), tr.optical.segment(KIND[s]), 1.0 / tr.optical.rate_hz)
            cells.append(f"{np.degrees(h.rms_rad):.1f} / {np.degrees(np.nanpercentile(h.residual_rad, 95)):.1f}")
        he_rows.append([f"{n:02d}"] + cells)
    hd_rows = [[f"{n:02d}"] + [f"{np.degrees(headings[n][s][0]):+.0f} ({np.degrees(headings[n][s][1]):.0f})" for s in SEGMENTS[1:]]
               for n in sorted(headings)]
    hv_rows = [[f"{n:02d}"] + [f"{np.degrees(headings_vqf[n][s][0]):+.0f} ({np.degrees(headings_vqf[n][s][1]):.0f})" for s in SEGMENTS[1:]]
               + [f"{align_q[n]['dip_spread_deg']:.1f}", "yes" if align_q[n]["consistent"] else "**no**"]
               for n in sorted(headings_vqf)]
    tri_rows = []
    for n in (13, 15, 18):
        tn = triad_normals(trials[n], lags[n])
        tri_rows.append([f"{n:02d}"] + [f"[{', '.join(f'{v:+.2f}' for v in tn[c][0])}] ({np.degrees(tn[c][1]):.1f})" for c in ("ST", "UA", "LA", "HA")])
    # The ST triad (on the chest IMU case) in the optical thorax frame: the IMU's yaw on the body.
    m = trials[1].markers.marker
    p1, p2, p3 = (np.nanmean(m(f"ST{i}"), axis=0) for i in (1, 2, 3))
    nrm = np.cross(p2 - p1, p3 - p1)
    nrm /= np.linalg.norm(nrm)
    R = as_matrix(markley_mean(trials[1].optical.segment("chest")))
    v = R.T @ nrm
    v = v if v[0] > 0 else -v
    st_yaw, st_elev = np.degrees(np.arctan2(v[1], v[0])), np.degrees(np.arcsin(v[2]))
    q_chest = markley_mean(trials[1].imu.quat[:, sensor_column(trials[1].imu, "chest")])
    z_elev = np.degrees(np.arcsin(rotate(q_chest, [0.0, 0.0, 1.0])[2]))
    hc = cals["Functional"][0].vcs.get("quality", {}).get("heading_correction_deg")

    sections = {
        "command": "```\npython benchmarks/validate_upperlimb.py\n```\n\n"
                   f"Last run: {time.strftime('%Y-%m-%d')}, {time.perf_counter() - t0:.0f} s, data `{DATA.relative_to(DATA.parents[2]) if len(DATA.parents) > 2 else DATA}`.",
        "npose": section_npose(trials[1]),
        "lags": section_lags(lags, per_seg, trials),
        "calibration": section_calibration(cals),
        "table6": t6,
        "table6_diagnostic": t6d,
        "pertrial": section_pertrial(res, main_variants + extra_variants + diag_variants, lags),
        "handeye": md_table(["trial", "chest", "upper arm", "forearm", "hand"], he_rows),
        "headings": md_table(["trial", "upper arm", "forearm", "hand"], hd_rows),
        "headings_vqf": md_table(["trial", "upper arm", "forearm", "hand", "dip spread (°)", "consistent"], hv_rows),
        "triads": md_table(["trial", "ST (chest IMU)", "UA (upper arm IMU)", "LA (forearm IMU)", "HA (hand IMU)"], tri_rows)
                  + f"\n\nIn trial 01 the ST triad's normal (the chest IMU's z) lies {st_yaw:+.1f}° from the optical thorax's "
                    f"anterior axis about the vertical (+ = to the left) and {st_elev:.1f}° above it; the chest IMU's z axis is "
                    f"{z_elev:.1f}° above the horizontal by its own fusion. ergocap's `vcs.heading = \"elbow_flexion\"` "
                    f"correction on the same data is {'—' if hc is None else f'{hc:+.1f}°'}.",
    }
    # 4. The heading stage (ergocap.heading): one default configuration, chosen on 01-10, scored on 11-18.
    from _heading_eval import heading_part

    h_sections, h_figures = heading_part(trials, lags, s_file, s_plain, body)
    sections.update(h_sections)
    sections["command"] = ("```\npython benchmarks/validate_upperlimb.py\n```\n\n"
                           f"Last run: {time.strftime('%Y-%m-%d')}, {time.perf_counter() - t0:.0f} s, data "
                           f"`{DATA.relative_to(DATA.parents[2]) if len(DATA.parents) > 2 else DATA}`.")
    for k, val in sections.items():
        print(f"\n## {k}\n{val}")
    if write:
        IMG.mkdir(parents=True, exist_ok=True)
        plot_wrist(trials, lags, fns, oracle, IMG / "validation_wrist.png")
        plot_headings(headings, IMG / "validation_headings.png")
        plot_residuals(trials, lags, X18, IMG / "validation_residuals.png")
        text = DOC.read_text() if DOC.exists() else "# Validation against optical motion capture\n"
        for k, val in sections.items():
            text = replace_section(text, k, val)
        DOC.write_text(text)
        print(f"\nwrote {DOC} and {IMG}/validation_*.png")
    return {"best": best, "results": res, "lags": lags, "heading": h_figures}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-write", action="store_true", help="print the sections, do not touch docs/")
    a = ap.parse_args(argv)
    run(write=not a.no_write)
    return 0


if __name__ == "__main__":
    sys.exit(main())
