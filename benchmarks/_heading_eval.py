"""The heading stage (ergocap.heading) on upperlimb_imu_optical: choice on 01-10, score on 11-18.

Used by ``validate_upperlimb.py`` (generated sections ``heading_*`` of docs/validation.md)
and by ``tests/heading/test_upperlimb_real.py``.

Protocol, the README's: sensor-to-segment calibration from the N-pose (0-1 s of trial 01)
and the functional trials 02-05; the heading stage's magnetometer prior is fitted on those
recordings plus 09 and 10 (``--heading-trial``: shoulder elevation and rotation turn the
upper-arm IMU, which 01-05 do not). Every later recording is corrected by the online
estimator from that prior. Nothing optical enters the IMU side.

Heading truth, for the diagnostics only: each IMU case carries a marker triad (ST, UA,
LA, HA); hand-eye between the IMU orientation and the triad frame (the triad-to-case
rotation from trial 18, constant: the triad is rigid on the case) gives each IMU's fusion
frame in the lab per trial, hence its heading against the chest IMU's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np

from ergocap.calibration import calibrate
from ergocap.heading import (
    HeadingConfig,
    MagnetometerPrior,
    apply_heading,
    headings_for_calibration,
)
from ergocap.heading.config import config_of
from ergocap.heading.constraints import JointConstraints, joint_constraints
from ergocap.kinematics import compute_kinematics
from ergocap.rotations import conjugate, from_matrix, multiply
from ergocap.validation.compare import compare_angles
from ergocap.validation.diagnostics import earth_frames, hand_eye, heading_and_tilt, quaternions_on_optical_clock
from ergocap.validation.upperlimb import sensor_column

SEGMENTS = ("chest", "right_upper_arm", "right_forearm", "right_hand")
KIND = {"chest": "chest", "right_upper_arm": "upper_arm", "right_forearm": "forearm", "right_hand": "hand"}
TRIAD = {"chest": "ST", "right_upper_arm": "UA", "right_forearm": "LA", "right_hand": "HA"}
FUNCTIONAL = {"elbow_flexion": 2, "elbow_pronation": 3, "wrist_flexion": 4, "wrist_deviation": 5}
HEADING_TRIALS = (9, 10)
DEV_TRIALS = (1, 3, 4, 5, 6, 7, 8, 9, 10)
EVAL_TRIALS = tuple(range(11, 19))
DOFS = ("right_shoulder_flexion", "right_shoulder_abduction", "right_shoulder_rotation", "right_elbow_flexion",
        "right_elbow_pronation", "right_wrist_flexion", "right_wrist_deviation")
SHORT = {"right_shoulder_flexion": "sh. flex", "right_shoulder_abduction": "sh. abd", "right_shoulder_rotation": "sh. rot",
         "right_elbow_flexion": "el. flex", "right_elbow_pronation": "el. pron", "right_wrist_flexion": "wr. flex",
         "right_wrist_deviation": "wr. dev"}
#: Issue 9's floors (degrees, RMSE after offset removal): every DOF of trial 18, and every
#: DOF of 11-17 whose optical range (5-95 %) exceeds 20°.
FLOOR_DEG = {"right_shoulder_flexion": 6.0, "right_shoulder_abduction": 6.0, "right_shoulder_rotation": 10.0,
             "right_elbow_flexion": 5.0, "right_elbow_pronation": 10.0, "right_wrist_flexion": 8.0,
             "right_wrist_deviation": 8.0}
RANGE_FOR_FLOOR_DEG = 20.0
#: Correlation sign is judged where the DOF moved at least this much (below, noise decides it).
RANGE_FOR_SIGN_DEG = 10.0


def default_config(suit) -> HeadingConfig:
    """The example suit's ``[heading]`` table (the one default configuration)."""
    return config_of(suit)


# --------------------------------------------------------------------------------------
# Truth (diagnostic): each IMU's fusion frame in the lab from its marker triad
# --------------------------------------------------------------------------------------

def triad_orientation(trial, cluster: str) -> np.ndarray:
    """``q_GCS_triad`` (N, 4): x from marker 1 to 2, z the plane normal of markers 1-3."""
    m = trial.markers.marker
    p1, p2, p3 = m(cluster + "1"), m(cluster + "2"), m(cluster + "3")
    x = (p2 - p1) / np.linalg.norm(p2 - p1, axis=1, keepdims=True)
    n = np.cross(p2 - p1, p3 - p1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return from_matrix(np.stack([x, np.cross(n, x), n], -1))


def _imu_on_optical(trial, lag, seg, quat=None):
    q = trial.imu.quat if quat is None else quat
    j = sensor_column(trial.imu, seg)
    return quaternions_on_optical_clock(trial.imu.time_s, q[:, j], trial.optical.time_s, lag.lag_s)


class TriadTruth:
    """Heading of each arm IMU's fusion frame against the chest IMU's, per trial, from the triads."""

    def __init__(self, trials: dict, lags: dict, ref: int = 18) -> None:
        self.trials, self.lags = trials, lags
        tr = trials[ref]
        self.X = {s: hand_eye(_imu_on_optical(tr, lags[ref], s), triad_orientation(tr, TRIAD[s]), 1.0 / tr.optical.rate_hz).q_TRF_BCS
                  for s in SEGMENTS}
        self._cache: dict[int, dict[str, float]] = {}

    def frames(self, n: int, quat=None) -> dict[str, np.ndarray]:
        tr = self.trials[n]
        return {s: earth_frames(_imu_on_optical(tr, self.lags[n], s, quat), triad_orientation(tr, TRIAD[s]), self.X[s])
                for s in SEGMENTS}

    def headings(self, n: int) -> dict[str, float]:
        """rad; the correction each arm IMU needs to be in the chest IMU's frame."""
        if n not in self._cache:
            Y = self.frames(n)
            self._cache[n] = {s: float(heading_and_tilt(multiply(conjugate(Y["chest"]), Y[s]))[0]) for s in SEGMENTS[1:]}
        return self._cache[n]

    def errors_deg(self, n: int, offsets_rad: np.ndarray, rec) -> dict[str, float]:
        """RMS over the samples with a correction of (applied − true) heading, per arm sensor."""
        out = {}
        for s in SEGMENTS[1:]:
            j = sensor_column(rec, s)
            d = offsets_rad[:, j]
            ok = d != 0.0
            if not ok.any():
                out[s] = float("nan")
                continue
            e = np.angle(np.exp(1j * (d[ok] - self.headings(n)[s])))
            out[s] = float(np.degrees(np.sqrt(np.mean(e ** 2))))
        return out


# --------------------------------------------------------------------------------------
# The pipeline: session prior + calibration, then every recording
# --------------------------------------------------------------------------------------

@dataclass
class Run:
    name: str
    calibration: Any
    prior: MagnetometerPrior | None
    recordings: dict[int, Any]  # corrected
    offsets: dict[int, np.ndarray]
    reports: dict[int, Any]
    notes: list[str]


def run_pipeline(trials: dict, suit, config: HeadingConfig | None = None, name: str = "default",
                 heading_trials=HEADING_TRIALS, offline: bool = False, functional: bool = True,
                 constraints_from: str | None = None, numbers=None, calibration_kw: dict | None = None) -> Run:
    """Calibrate with the README protocol through the heading stage, then correct ``numbers``.

    ``constraints_from``: build joint constraints from this run's calibration and correct
    the recordings with ``magnetometer+constraints``. ``calibration_kw``: passed to
    ``calibrate`` (``hinge``, ``max_secondary_twist_deg``, ``hinge_to_parent``).
    """
    cfg = config if config is not None else default_config(suit)
    s = replace(suit, heading=cfg.to_dict() | {"tau_s": cfg.tau_s})
    static = [trials[1].imu]
    func = [trials[n].imu for n in FUNCTIONAL.values()]
    extra = [trials[n].imu for n in heading_trials]
    st, fu, prior, notes = headings_for_calibration(s, static, func, extra, config=cfg, offline=offline)
    f = dict(zip(FUNCTIONAL, fu)) if functional else {}
    cal = calibrate(s, {"npose": st[0].window(0.0, 1.0)}, f, **(calibration_kw or {}))
    jc = None
    if constraints_from is not None or cfg.uses_constraints:
        # As the pipeline does: the joint axes of this calibration (ergocap.calibration.domain.with_joint_axes).
        jc = JointConstraints(joint_constraints(cal, list(suit.segments)))
        cfg = cfg.with_(method="magnetometer+constraints")
    recs, offs, reps = {}, {}, {}
    for n in (numbers or sorted(trials)):
        from ergocap.heading.session import _estimate

        if cfg.method == "none":
            recs[n], offs[n], reps[n] = trials[n].imu, np.zeros(trials[n].imu.valid.shape), None
            continue
        res = _estimate(trials[n].imu, s, cfg, prior, jc, offline)
        recs[n], offs[n], reps[n] = res.recording, res.offset_rad, res.report
    return Run(name, cal, prior, recs, offs, reps, notes)


def score(run: Run, trials: dict, lags: dict, suit, body, numbers=EVAL_TRIALS) -> dict[int, dict]:
    """Per trial, ``compare_angles`` of every DOF (RMSE after offset removal, offset, correlation)."""
    out = {}
    for n in numbers:
        k = compute_kinematics(run.recordings[n], suit, run.calibration, body)
        ang = {nm: k.angles_rad[:, i] for i, nm in enumerate(k.angle_names)}
        tr = trials[n]
        out[n] = compare_angles(k.time_s, ang, tr.optical.time_s, tr.optical_angles_rad, lags[n].lag_s, names=DOFS, trim_s=0.5)
    return out


def floor_status(n: int, dof: str, c) -> str:
    """``"met"``, ``"missed"`` or ``"n/a"`` (a DOF of 11-17 that moved ≤ 20°)."""
    rng = math.degrees(c.range_optical_rad)
    if n != 18 and not rng > RANGE_FOR_FLOOR_DEG:
        return "n/a"
    return "met" if math.degrees(c.rmse_rad) <= FLOOR_DEG[dof] else "missed"


def sign_ok(c) -> bool | None:
    """Positive correlation where the DOF moved more than 10°; None where it did not."""
    if not math.degrees(c.range_optical_rad) > RANGE_FOR_SIGN_DEG or not np.isfinite(c.correlation):
        return None
    return bool(c.correlation > 0)


# --------------------------------------------------------------------------------------
# Report sections
# --------------------------------------------------------------------------------------

def md_table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def section_default(res: dict) -> tuple[str, dict]:
    """The one default configuration on 11-18: every DOF, RMSE / mean offset, floor, sign."""
    rows = []
    tally = {"met": 0, "missed": 0, "n/a": 0}
    missed, wrong_sign, wrong_small = [], [], []
    for n, comps in res.items():
        cells = []
        for d in DOFS:
            c = comps[d]
            st = floor_status(n, d, c)
            tally[st] += 1
            mark = {"met": " ✓", "missed": " **✗**", "n/a": ""}[st]
            sg = sign_ok(c)
            if sg is False:
                big = math.degrees(c.range_optical_rad) > RANGE_FOR_FLOOR_DEG
                (wrong_sign if big else wrong_small).append(f"{n} {SHORT[d]}")
            cells.append(f"{math.degrees(c.rmse_rad):.2f} / {math.degrees(c.offset_rad):+.0f}{mark}" + (" (sign ✗)" if sg is False else ""))
            if st == "missed":
                missed.append((n, d, math.degrees(c.rmse_rad)))
        rows.append([f"{n}"] + cells + [" / ".join(f"{math.degrees(comps[d].range_optical_rad):.0f}" for d in DOFS)])
    header = ["trial"] + [SHORT[d] for d in DOFS] + ["optical range (5-95 %), °"]
    floors = "Floors (°): " + ", ".join(f"{SHORT[d]} ≤ {FLOOR_DEG[d]:g}" for d in DOFS)
    txt = "\n\n".join([
        md_table(header, rows),
        floors + f"; ✓ met, **✗** missed, no mark: a DOF of 11-17 that moved ≤ {RANGE_FOR_FLOOR_DEG:g}° (no floor). "
        f"Cells: RMSE after offset removal / mean offset (IMU − optical). Sign: correlation > 0 wherever the DOF moved "
        f"more than {RANGE_FOR_SIGN_DEG:g}°.",
        f"**{tally['met']} floors met, {tally['missed']} missed** ({tally['n/a']} cells without a floor). Sign: "
        + (f"**wrong** where the DOF moved more than {RANGE_FOR_FLOOR_DEG:g}°: " + ", ".join(wrong_sign) if wrong_sign else
           f"right on every DOF that moved more than {RANGE_FOR_FLOOR_DEG:g}°")
        + (f"; wrong where it moved {RANGE_FOR_SIGN_DEG:g}-{RANGE_FOR_FLOOR_DEG:g}° (the correlation of a small cross-talk "
           "motion): " + ", ".join(wrong_small) if wrong_small else "") + ".",
    ])
    return txt, {"tally": tally, "missed": missed, "wrong_sign": wrong_sign, "wrong_sign_small": wrong_small}


def section_shoulder_conditioning(run: Run, trials: dict, lags: dict, suit, body, numbers=EVAL_TRIALS) -> tuple[str, dict]:
    """The shoulder away from and near its ZXY gimbal lock, and two decomposition-free figures.

    Per trial: the share of samples whose abduction, optical or IMU (what ergocap's note
    flags), is within the conditioning margin of ±90°; shoulder flexion and rotation RMSE on
    the samples outside it and inside it; and the humerothoracic rotation's residual after
    the best constant rotations on both sides (hand-eye), which no decomposition enters.
    (The humeral elevation, the angle between the two long axes, is decomposition-free too
    but not offset-free: a constant frame offset changes it by a varying amount.)
    """
    from ergocap.kinematics.conditioning import DEFAULT_MARGIN_DEG
    from ergocap.validation.compare import on_optical_clock
    from ergocap.validation.optical import joint_rotation

    lim = math.radians(90.0 - DEFAULT_MARGIN_DEG)
    rows, figs = [], {}
    for n in numbers:
        tr, lag = trials[n], lags[n]
        k = compute_kinematics(run.recordings[n], suit, run.calibration, body)
        ang = {nm: k.angles_rad[:, i] for i, nm in enumerate(k.angle_names)}
        ic, iu = k.segments.index("chest"), k.segments.index("right_upper_arm")
        q_imu = multiply(conjugate(k.q_VCS_BCS[:, ic]), k.q_VCS_BCS[:, iu])
        q_opt = joint_rotation(tr.optical, "chest", "upper_arm")
        opt = tr.optical_angles_rad
        abd_imu = on_optical_clock(k.time_s, ang["right_shoulder_abduction"], tr.optical.time_s, lag.lag_s)
        with np.errstate(invalid="ignore"):
            near = (np.abs(opt["right_shoulder_abduction"]) > lim) | (np.abs(abd_imu) > lim)
        dofs = ("right_shoulder_flexion", "right_shoulder_rotation")
        parts = {}
        for label, keep in (("out", ~near), ("in", near)):
            o = {d: np.where(keep, opt[d], np.nan) for d in dofs}
            parts[label] = (compare_angles(k.time_s, ang, tr.optical.time_s, o, lag.lag_s, names=dofs, trim_s=0.5)
                            if keep.sum() > 20 else None)
        qi = quaternions_on_optical_clock(k.time_s, q_imu, tr.optical.time_s, lag.lag_s)
        ok = np.all(np.isfinite(qi), 1) & np.all(np.isfinite(q_opt), 1)
        he = hand_eye(qi[ok], q_opt[ok], 1.0 / tr.optical.rate_hz)

        def cell(label):
            c = parts[label]
            return "—" if c is None else " / ".join(f"{math.degrees(c[d].rmse_rad):.1f}" for d in dofs)

        figs[n] = {"near_share": float(near.mean()), "out": parts["out"], "in": parts["in"],
                   "geodesic_rms_deg": math.degrees(he.rms_rad)}
        rows.append([f"{n}", f"{100 * near.mean():.0f} %", cell("out"), cell("in"), f"{math.degrees(he.rms_rad):.2f}"])
    txt = md_table(["trial", f"abduction within {DEFAULT_MARGIN_DEG:g}° of ±90° (optical or IMU)",
                    "sh. flex / rot RMSE outside (°)", "sh. flex / rot RMSE inside (°)",
                    "humerothoracic rotation residual after constant frame offsets (°)"], rows)
    return txt, figs


def section_headings(truth: TriadTruth, runs: list[Run], numbers) -> str:
    """Heading error (RMS over the corrected samples) against the triads, per trial and sensor."""
    header = ["trial", "DOT frames vs chest (triads): UA / FA / HA"] + [f"{r.name}: UA / FA / HA" for r in runs]
    rows = []
    for n in numbers:
        th = truth.headings(n)
        cells = [" / ".join(f"{math.degrees(th[s]):+.0f}" for s in SEGMENTS[1:])]
        for r in runs:
            e = truth.errors_deg(n, r.offsets[n], r.recordings[n])
            cells.append(" / ".join("—" if not np.isfinite(e[s]) else f"{e[s]:.1f}" for s in SEGMENTS[1:]))
        rows.append([f"{n:02d}"] + cells)
    dev = [n for n in numbers if n in DEV_TRIALS]
    ev = [n for n in numbers if n in EVAL_TRIALS]
    for label, ns in (("RMS 01-10", dev), ("RMS 11-18", ev)):
        cells = ["—"]
        for r in runs:
            E = np.array([[truth.errors_deg(n, r.offsets[n], r.recordings[n])[s] for s in SEGMENTS[1:]] for n in ns])
            cells.append(" / ".join(f"{np.sqrt(np.nanmean(E[:, k] ** 2)):.1f}" for k in range(3)))
        rows.append([f"**{label}**"] + cells)
    return md_table(header, rows)


def dev_joint_score(res: dict) -> float:
    """Mean RMSE over the dev trials' DOFs that moved more than 20° (the choice criterion's second half)."""
    v = [math.degrees(c.rmse_rad) for comps in res.values() for c in comps.values()
         if math.degrees(c.range_optical_rad) > RANGE_FOR_FLOOR_DEG and np.isfinite(c.rmse_rad)]
    return float(np.mean(v)) if v else float("nan")


def section_variants(results: dict[str, dict], numbers) -> str:
    blocks = []
    for n in numbers:
        rows = [[v] + [f"{math.degrees(res[n][d].rmse_rad):.2f}" for d in DOFS] for v, res in results.items()]
        blocks.append(f"**Trial {n}**\n\n" + md_table(["variant"] + [SHORT[d] for d in DOFS], rows))
    return "\n\n".join(blocks)


def section_warnings(run: Run) -> str:
    rows = []
    for n, rep in run.reports.items():
        if rep is None:
            continue
        for w in rep.warnings:
            rows.append([f"{n:02d}", w.sensor, f"{w.start_s:.2f}-{w.end_s:.2f}", w.reason])
    rows += [["session", "—", "—", n] for n in run.notes if n.startswith("heading prior")]
    return md_table(["trial", "sensor", "span (s)", "reason"], rows) if rows else "No warnings."


def wrist_gain_split(trials: dict, lags: dict, n: int) -> dict[str, tuple[float, float]]:
    """Wrist flexion RMSE and gain error (slope of error on the optical angle) with IMU or optical forearm/hand.

    Each IMU segment is mapped through this trial's own hand-eye rotations (a diagnostic
    oracle), so what remains is what the IMU orientations themselves carry.
    """
    from ergocap.validation.compare import wrap
    from ergocap.validation.optical import OpticalSegments, optical_joint_angles

    tr, lag = trials[n], lags[n]
    imu = {}
    for s in SEGMENTS:
        A = _imu_on_optical(tr, lag, s)
        h = hand_eye(A, tr.optical.segment(KIND[s]), 1.0 / tr.optical.rate_hz)
        imu[s] = multiply(multiply(h.q_GCS_ECS, A), h.q_TRF_BCS)
    o = tr.optical_angles_rad["right_wrist_flexion"]
    out = {}
    for label, use in (("IMU forearm + IMU hand", ("right_forearm", "right_hand")), ("optical forearm + IMU hand", ("right_hand",)),
                       ("IMU forearm + optical hand", ("right_forearm",))):
        q = {s: (imu[s] if s in use else tr.optical.segment(KIND[s])) for s in SEGMENTS}
        a = optical_joint_angles(OpticalSegments(tr.optical.time_s, tr.optical.rate_hz, "right", q))["right_wrist_flexion"]
        ok = np.isfinite(a) & np.isfinite(o)
        ok[: int(tr.optical.rate_hz / 2)] = False
        ok[-int(tr.optical.rate_hz / 2):] = False
        d = wrap(a - o)[ok]
        d -= d.mean()
        oc = np.unwrap(o[ok])
        oc -= oc.mean()
        out[label] = (float(np.degrees(np.sqrt(np.mean(d ** 2)))), float(np.polyfit(oc, d, 1)[0]))
    return out


def time_shift_scan(run: Run, trials, lags, suit, body, n: int, seg: str, shifts_ms=(-40, -20, 0, 20, 40)) -> dict[int, float]:
    """Wrist flexion RMSE with one sensor's samples shifted in time (per-sensor clock offsets)."""
    from ergocap.rotations import interpolate

    base = run.recordings[n]
    j = sensor_column(base, seg)
    out = {}
    for dt in shifts_ms:
        q = base.quat.copy()
        ok = np.all(np.isfinite(q[:, j]), axis=1)
        t = np.clip(base.time_s - dt / 1000.0, base.time_s[ok][0], base.time_s[ok][-1])
        q[:, j] = interpolate(base.time_s[ok], q[ok, j], t)
        k = compute_kinematics(replace(base, quat=q), suit, run.calibration, body)
        ang = {nm: k.angles_rad[:, i] for i, nm in enumerate(k.angle_names)}
        c = compare_angles(k.time_s, ang, trials[n].optical.time_s, trials[n].optical_angles_rad, lags[n].lag_s,
                           names=["right_wrist_flexion"], trim_s=0.5)
        out[dt] = math.degrees(c["right_wrist_flexion"].rmse_rad)
    return out


def timed(f: Callable, *a, **k):
    import time

    t0 = time.perf_counter()
    r = f(*a, **k)
    return r, time.perf_counter() - t0


# --------------------------------------------------------------------------------------
# Everything for docs/validation.md
# --------------------------------------------------------------------------------------

def variants(cfg: HeadingConfig) -> list[tuple[str, dict]]:
    """Configurations compared on 01-10 (name, run_pipeline keyword arguments)."""
    return [
        ("default", {}),
        ("prior from 01-05 only", {"heading_trials": ()}),
        ("gate 0.12", {"config": cfg.with_(gate=0.12)}),
        ("zero prior 0.5 s", {"config": cfg.with_(hard_iron_prior_weight_s=0.5)}),
        ("zero prior 5 s", {"config": cfg.with_(hard_iron_prior_weight_s=5.0)}),
        ("hard iron = prior only", {"config": cfg.with_(hard_iron="prior")}),
        ("memory 10 s", {"config": cfg.with_(tau_s=10.0)}),
        ("offline (whole recording)", {"offline": True}),
        ("magnetometer only (no joint constraints)", {"config": cfg.with_(method="magnetometer")}),
    ]


#: Sensor-to-segment constructions compared on 01-10 (name, ``calibrate`` keyword arguments);
#: the first is the default (``ergocap.calibration.refine_functional``).
CALIBRATION_VARIANTS: tuple[tuple[str, dict | None], ...] = (
    ("default: hinge → humerus through the N-pose, twist check 20°", {}),
    ("hinge → humerus, no twist check (deviation axis kept)", {"max_secondary_twist_deg": None}),
    ("thesis Eq. 18-19: hinge = forearm y, deviation kept (previous default)", {"hinge": "distal", "max_secondary_twist_deg": None}),
    ("thesis Eq. 18 + twist check", {"hinge": "distal"}),
    ("hinge seen from the upper arm during trial 02 (hinge_to_parent)", {"hinge_to_parent": True}),
    ("N-pose only (no functional axes)", None),
)


def offset_error_deg(res: dict) -> float:
    """Mean |mean offset| (IMU − optical) over the DOFs that moved > 20°.

    Both sides use the same decomposition, so an anatomically right IMU frame has no
    offset; what is left is the frames' error in the absolute angle (for a static frame,
    how far the N-pose was from the anatomical zero), which the mean-offset RMSE hides and
    an ergonomic score (absolute thresholds) does not.
    """
    v = [abs(math.degrees(c.offset_rad)) for comps in res.values() for c in comps.values()
         if math.degrees(c.range_optical_rad) > RANGE_FOR_FLOOR_DEG and np.isfinite(c.offset_rad)]
    return float(np.mean(v)) if v else float("nan")


def tally_floors(res: dict) -> tuple[int, int, list[str]]:
    """(floors met, floors applicable, wrong signs where the DOF moved > 20°)."""
    met = n_app = 0
    wrong = []
    for n, comps in res.items():
        for d in DOFS:
            c = comps[d]
            st = floor_status(n, d, c)
            if st != "n/a" and np.isfinite(c.rmse_rad):
                n_app += 1
                met += st == "met"
            if math.degrees(c.range_optical_rad) > RANGE_FOR_FLOOR_DEG and sign_ok(c) is False:
                wrong.append(f"{n} {SHORT[d]}")
    return met, n_app, wrong


def calibration_part(trials: dict, lags: dict, suit_file, s_plain, body) -> tuple[dict[str, str], dict]:
    """The sensor-to-segment construction: choice on 01-10 (03-10 have optical angles), 11-18 diagnostic."""
    dev_rows, eval_rows, figures = [], [], {}
    for name, kw in CALIBRATION_VARIANTS:
        r = run_pipeline(trials, suit_file, name=name, functional=kw is not None, calibration_kw=kw)
        dev = score(r, trials, lags, s_plain, body, numbers=(3, 4, 5, 6, 7, 8, 9, 10))
        ev = score(r, trials, lags, s_plain, body)
        m, a, w = tally_floors(dev)
        dev_rows.append([name, f"{m} / {a}", ", ".join(w) or "none", f"{dev_joint_score(dev):.2f}", f"{offset_error_deg(dev):.1f}"])
        if not figures:
            warnings = "\n".join(f"- {w}" for w in r.calibration.warnings) or "No warnings."
        m, a, w = tally_floors(ev)
        eval_rows.append([name, f"{m} / {a}", ", ".join(w) or "none", f"{dev_joint_score(ev):.2f}", f"{offset_error_deg(ev):.1f}"])
        figures[name] = {"eval": ev, "dev": dev}
    head = ["construction", "floors met", "wrong sign (moved > 20°)", "mean RMSE, DOFs that moved > 20° (°)",
            "mean absolute-offset error (°)"]
    return {"calibration_choice": md_table(head, dev_rows), "calibration_warnings": warnings,
            "calibration_eval": md_table(head, eval_rows)}, figures


def heading_part(trials: dict, lags: dict, suit_file, s_plain, body) -> tuple[dict[str, str], dict]:
    """All ``heading_*`` sections and the figures the tests and the summary use."""
    import time

    cfg = default_config(suit_file)
    truth = TriadTruth(trials, lags)
    numbers = sorted(lags)  # every trial with an optical record (not 02)
    runs: dict[str, Run] = {}
    dev_scores: dict[str, float] = {}
    eval_scores: dict[str, dict] = {}
    t_run = {}
    for name, kw in variants(cfg):
        r, dt = timed(run_pipeline, trials, suit_file, name=name, **kw)
        runs[name], t_run[name] = r, dt
        dev_scores[name] = dev_joint_score(score(r, trials, lags, s_plain, body, numbers=(3, 4, 5, 6, 7, 8, 9, 10)))
        eval_scores[name] = score(r, trials, lags, s_plain, body)
    none = run_pipeline(trials, suit_file, config=cfg.with_(method="none"), name="none (each DOT's own frame)")
    eval_scores["none (each DOT's own frame)"] = score(none, trials, lags, s_plain, body)
    n_cal = run_pipeline(trials, suit_file, name="default, N-pose only calibration", functional=False)
    eval_scores["default, N-pose only calibration"] = score(n_cal, trials, lags, s_plain, body)
    default = runs["default"]
    # Choice table (01-10 only).
    rows = []
    for name, _ in variants(cfg):
        r = runs[name]
        E = np.array([[truth.errors_deg(n, r.offsets[n], r.recordings[n])[s] for s in SEGMENTS[1:]]
                      for n in DEV_TRIALS if n in lags and n not in (5, 6)])
        rms = np.sqrt(np.nanmean(E ** 2, axis=0))
        # The disturbed calibration trials: how much of the forearm and hand has an orientation at all.
        cov = [float(np.isfinite(r.recordings[n].quat[:, sensor_column(r.recordings[n], s), 0]).mean())
               for n in (5, 6) for s in ("right_forearm", "right_hand")]
        rows.append([name, " / ".join(f"{x:.1f}" for x in rms), f"{np.sqrt(np.nanmean(E ** 2)):.2f}", f"{dev_scores[name]:.2f}",
                     " / ".join(f"{100 * c:.0f}" for c in cov)])
    choice = md_table(["configuration", "heading error vs triads, 01 03 04 07-10 (RMS °): UA / FA / HA", "all (°)",
                       "mean RMSE of the DOFs that moved > 20°, trials 03-10 (°)",
                       "output on the disturbed 05, 06 (%): FA / HA, FA / HA"], rows)
    default_txt, default_fig = section_default(eval_scores["default"])
    gimbal_txt, gimbal_fig = section_shoulder_conditioning(default, trials, lags, s_plain, body)
    # Online vs offline on 11-18.
    diff = []
    for n in EVAL_TRIALS:
        for d in DOFS:
            a, b = eval_scores["default"][n][d], eval_scores["offline (whole recording)"][n][d]
            diff.append(abs(math.degrees(a.rmse_rad - b.rmse_rad)))
    # Time per recording of the online estimator (whole recording in one block, and 1-frame blocks).
    from ergocap.heading import HeadingEstimator
    from ergocap.heading.estimator import _segments_of

    rec = trials[18].imu
    segs = _segments_of(rec, suit_file)
    prior = default.prior
    t0 = time.perf_counter()
    HeadingEstimator(segs, rec.rate_hz, cfg, prior=prior).update(rec.time_s, rec.quat, rec.mag, rec.gyr)
    t_batch = time.perf_counter() - t0
    est = HeadingEstimator(segs, rec.rate_hz, cfg, prior=prior)
    t0 = time.perf_counter()
    for i in range(rec.n_samples):
        est.update(rec.time_s[i:i + 1], rec.quat[i:i + 1], rec.mag[i:i + 1], rec.gyr[i:i + 1])
    t_frame = (time.perf_counter() - t0) / rec.n_samples
    wrist = {n: wrist_gain_split(trials, lags, n) for n in (15, 16)}
    shifts = {seg: time_shift_scan(default, trials, lags, s_plain, body, 16, seg) for seg in ("right_hand", "right_forearm")}
    wrows = [[f"{n}", label, f"{v[0]:.1f}", f"{v[1]:+.3f}"] for n, d in wrist.items() for label, v in d.items()]
    srows = [[seg.replace("right_", "")] + [f"{v:.1f}" for v in sc.values()] for seg, sc in shifts.items()]
    sections = {
        "heading_choice": choice,
        "heading_default": default_txt,
        "heading_gimbal": gimbal_txt,
        "heading_errors": section_headings(truth, [default, runs["offline (whole recording)"], runs["prior from 01-05 only"]],
                                           numbers),
        "heading_variants": section_variants(eval_scores, EVAL_TRIALS),
        "heading_warnings": section_warnings(default),
        "heading_wrist": md_table(["trial", "segments from", "wr. flex RMSE (°)", "gain error"], wrows) + "\n\n"
        + md_table(["sensor shifted (trial 16)"] + [f"{k:+d} ms" for k in next(iter(shifts.values()))], srows),
        "heading_online": (f"Online against offline on trials 11-18, every DOF: the RMSEs differ by {np.median(diff):.2f}° "
                           f"(median) and {np.max(diff):.2f}° at most. Time of the online estimator on trial 18 "
                           f"({rec.n_samples} frames, 4 IMUs): {t_batch * 1000:.0f} ms as one block, "
                           f"{t_frame * 1e6:.0f} µs per frame fed one frame at a time; a whole pipeline run (prior fit, "
                           f"calibration trials, 17 recordings) {t_run['default']:.1f} s."),
    }
    figures = {"default": default_fig, "gimbal": gimbal_fig, "eval": eval_scores["default"], "diff_online_offline_deg": float(np.max(diff)),
               "t_frame_s": t_frame, "runs": runs}
    return sections, figures
