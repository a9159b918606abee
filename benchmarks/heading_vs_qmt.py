#!/usr/bin/env python3
"""ergocap's heading stage against qmt's ``headingCorrection`` on the upper-limb trials: accuracy and time.

    python benchmarks/heading_vs_qmt.py [--update-doc]

Peer: ``qmt.headingCorrection`` 0.2.4 (Laidig et al.; pip ``qmt``, the ``heading-bench``
extra), the kinematic-constraint heading correction of a pair of segments: 2-DoF
("euler" constraint) for the elbow (upper arm → forearm) and the wrist (forearm → hand),
3-DoF (angle ranges) for the shoulder (chest → upper arm), chained: each pair corrects
the distal sensor into the proximal one's corrected frame. Its default settings (8 s
backward windows, estimates at 1 Hz on 5 Hz data, stillness detection): the online,
causal use. Joint axes for qmt are the ones ergocap's calibration gives (the same
``q_TRF_BCS`` as ours), the shoulder's ranges generous humerothoracic ones
(flexion -60…180°, ab/adduction -150…60°, rotation -90…120°, ISB ZXY).

Ours: the default configuration of ``examples/upperlimb_imu_optical/suit.toml``
(magnetometer with the session's hard-iron prior), online. Difference of method: ours
uses the magnetometer, qmt does not (it is meant for magnetometer-free fusion); both
start from the DOTs' own orientations.

Accuracy: heading error of each arm IMU against the chest IMU (truth from the marker
triads on the IMU cases, as in docs/validation.md) and the joint-angle RMSE against the
optical angles, with the same calibration, on trials 11-18. Time: wall time per trial
(median over the trials) of the correction alone, same process, same data.
Prints markdown, then ONE JSON line.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import REPO, emit, machine  # noqa: E402
from ergocap.heading.config import config_of  # noqa: E402
from _heading_eval import (  # noqa: E402
    DOFS,
    EVAL_TRIALS,
    SEGMENTS,
    SHORT,
    Run,
    TriadTruth,
    md_table,
    run_pipeline,
    score,
)

DATA = REPO.parent / "shared" / "data" / "upperlimb_imu_optical"
#: ISB axes (X anterior, Y up, Z right) in ergocap's BCS (x anterior, y left, z up): columns.
R_BCS_ISB = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
SHOULDER_RANGES_DEG = [[-60.0, 180.0], [-150.0, 60.0], [-90.0, 120.0]]


def qmt_chain(rec, cal, suit) -> tuple[np.ndarray, float]:
    """Offsets (N, S) from qmt.headingCorrection on chest→upper arm (3D), →forearm, →hand (2D); and seconds."""
    import qmt

    from ergocap.rotations import as_matrix, from_matrix, multiply

    cols = suit.match(rec)
    t = rec.time_s - rec.time_s[0]
    t = np.arange(len(t)) / rec.rate_hz  # qmt asserts an exactly equidistant time vector
    q = {s: rec.quat[:, cols[s]] for s in SEGMENTS}
    g = {s: rec.gyr[:, cols[s]] for s in SEGMENTS}
    X = {s: as_matrix(cal.segments[s].q_TRF_BCS) for s in SEGMENTS}
    offs = np.zeros((rec.n_samples, len(rec.sensor_ids)))
    q_isb = from_matrix(R_BCS_ISB)
    t0 = time.perf_counter()
    corrected = {"chest": q["chest"]}
    pairs = [("chest", "right_upper_arm", None), ("right_upper_arm", "right_forearm", (X["right_upper_arm"][:, 1], X["right_forearm"][:, 2])),
             ("right_forearm", "right_hand", (X["right_forearm"][:, 0], X["right_hand"][:, 1]))]
    for p, c, axes in pairs:
        q1, q2 = corrected[p], q[c]
        if axes is None:
            s1 = multiply(multiply(q1, cal.segments[p].q_TRF_BCS), q_isb)
            s2 = multiply(multiply(q2, cal.segments[c].q_TRF_BCS), q_isb)
            info = {"convention": "zxy", "angle_ranges": np.radians(SHOULDER_RANGES_DEG)}
            _, _, delta, _, _ = qmt.headingCorrection(g[p], g[c], s1, s2, t, np.eye(3), info)
        else:
            _, _, delta, _, _ = qmt.headingCorrection(g[p], g[c], q1, q2, t, np.stack(axes), None)
        d = np.asarray(delta, dtype=float).ravel()
        # quat1 is the proximal sensor already corrected into the chest's frame, so qmt's
        # delta brings the distal sensor into that same frame.
        offs[:, cols[c]] = d
        corrected[c] = multiply(np.stack([np.cos(d / 2), 0 * d, 0 * d, np.sin(d / 2)], -1), q2)
    return offs, time.perf_counter() - t0


PAIRS = (("chest", "right_upper_arm", "shoulder"), ("right_upper_arm", "right_forearm", "elbow"),
         ("right_forearm", "right_hand", "wrist"))


def pair_errors_deg(truth: TriadTruth, n: int, offs: np.ndarray, rec) -> dict[str, float]:
    """RMS over the samples of the error of each joint's relative heading (distal minus proximal correction)."""
    from ergocap.validation.upperlimb import sensor_column

    th = {"chest": 0.0, **truth.headings(n)}
    out = {}
    for p, c, name in PAIRS:
        dp, dc = offs[:, sensor_column(rec, p)], offs[:, sensor_column(rec, c)]
        ok = np.isfinite(dp) & np.isfinite(dc) & ((dc != 0.0) | (dp != 0.0) | (p == "chest"))
        e = np.angle(np.exp(1j * ((dc[ok] - dp[ok]) - (th[c] - th[p]))))
        out[name] = float(np.degrees(np.sqrt(np.mean(e ** 2)))) if e.size else float("nan")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--update-doc", action="store_true", help="rewrite the generated blocks of docs/validation.md and docs/performance.md")
    a = ap.parse_args(argv)
    try:
        import qmt  # noqa: F401
    except ImportError:
        raise SystemExit("heading_vs_qmt: the peer is missing: pip install -e '.[heading-bench]'")
    from dataclasses import replace

    from ergocap.body.model import build_body_model
    from ergocap.heading.session import _estimate
    from ergocap.validation.upperlimb import load_trial, suit, trial_lag
    import validate_upperlimb as V

    if not DATA.is_dir():
        raise SystemExit(f"heading_vs_qmt: data set not found: {DATA}")
    trials = {n: load_trial(DATA, n) for n in range(1, 19)}
    lags = {n: trial_lag(tr) for n, tr in trials.items() if n != 2}
    s_default, s_plain = suit(), suit(vcs_heading=None)
    body = build_body_model(list(s_plain.segments), height_m=float(s_plain.subject.get("height_m", 1.75)))
    ours = run_pipeline(trials, s_default, numbers=list(EVAL_TRIALS) + [1])
    cfg = config_of(s_default)
    truth = TriadTruth(trials, lags)
    t_ours, t_qmt = [], []
    peer = Run("qmt headingCorrection", ours.calibration, None, {}, {}, {}, [])
    for n in EVAL_TRIALS:
        rec = trials[n].imu
        t0 = time.perf_counter()
        _estimate(rec, s_default, cfg, ours.prior, None, False)
        t_ours.append(time.perf_counter() - t0)
        offs, dt = qmt_chain(rec, ours.calibration, s_plain)
        t_qmt.append(dt)
        q = rec.quat.copy()
        rz = np.stack([np.cos(offs / 2), 0 * offs, 0 * offs, np.sin(offs / 2)], -1)
        from ergocap.rotations import multiply

        q = multiply(rz, q)
        peer.recordings[n], peer.offsets[n] = replace(rec, quat=q), offs
    res_o = score(ours, trials, lags, s_plain, body)
    res_q = score(peer, trials, lags, s_plain, body)
    rows = []
    pe = {}
    for n in EVAL_TRIALS:
        eo = pair_errors_deg(truth, n, ours.offsets[n], ours.recordings[n])
        eq = pair_errors_deg(truth, n, peer.offsets[n], peer.recordings[n])
        pe[n] = {"ours": eo, "qmt": eq}
        rows.append([f"{n}", " / ".join(f"{eo[k]:.1f}" for _, _, k in PAIRS), " / ".join(f"{eq[k]:.1f}" for _, _, k in PAIRS)]
                    + [f"{math.degrees(res_o[n][d].rmse_rad):.1f} / {math.degrees(res_q[n][d].rmse_rad):.1f}" for d in DOFS])
    rms = {who: [float(np.sqrt(np.nanmean([pe[n][who][k] ** 2 for n in EVAL_TRIALS]))) for _, _, k in PAIRS] for who in ("ours", "qmt")}
    rows.append(["**RMS**", " / ".join(f"{x:.1f}" for x in rms["ours"]), " / ".join(f"{x:.1f}" for x in rms["qmt"])] + [""] * len(DOFS))
    acc = md_table(["trial", "relative heading error, ours: shoulder / elbow / wrist (°)", "qmt: shoulder / elbow / wrist (°)"]
                   + [f"{SHORT[d]} ours / qmt" for d in DOFS], rows)
    timing = md_table(["", "ours (ergocap.heading, online)", "qmt.headingCorrection (3 pairs)"],
                      [["median per trial (s)", f"{np.median(t_ours):.3f}", f"{np.median(t_qmt):.3f}"],
                       ["total, trials 11-18 (s)", f"{np.sum(t_ours):.2f}", f"{np.sum(t_qmt):.2f}"],
                       ["frames per second (median trial)", f"{np.median([trials[n].imu.n_samples for n in EVAL_TRIALS]) / np.median(t_ours):.0f}",
                        f"{np.median([trials[n].imu.n_samples for n in EVAL_TRIALS]) / np.median(t_qmt):.0f}"]])
    print(acc + "\n\n" + timing)
    m = machine()
    if a.update_doc:
        doc = REPO / "docs" / "validation.md"
        doc.write_text(V.replace_section(doc.read_text(), "heading_qmt", acc))
        perf = REPO / "docs" / "performance.md"
        body_txt = (timing + f"\n\nMeasured at commit `{m['ergocap'].get('commit')}` on {m['cpu']}, {m['nproc']} logical CPUs, "
                    f"Python {m['python']}; `python benchmarks/heading_vs_qmt.py --update-doc`.")
        perf.write_text(V.replace_section(perf.read_text(), "heading_qmt_time", body_txt))
    emit({"benchmark": "heading_vs_qmt", "trials": list(EVAL_TRIALS), "t_ours_s": t_ours, "t_qmt_s": t_qmt,
          "pair_heading_error_deg": pe, "pair_rms_deg": rms,
          "machine": m})
    return 0


if __name__ == "__main__":
    sys.exit(main())
