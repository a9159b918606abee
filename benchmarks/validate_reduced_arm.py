#!/usr/bin/env python3
"""The reduced subject-specific 7-DoF arm (thesis 3.5) on upperlimb_imu_optical: marker residuals, angles vs ISB.

    python benchmarks/validate_reduced_arm.py [--img docs/img]

The subject's arm is built from the optical static trial (segment lengths, the marker
clusters on the segments) and the optical functional trials (elbow flexion and
pronation axes, wrist flexion and deviation axes), then fitted to the three technical
markers of each segment (UA, LA, HA clusters) in every trial 11-18. Reported per trial:
marker residual RMS, fit time, and for each of the 7 angles its difference to the ISB
decomposition of the anatomical-marker frames (mean offset, RMS, RMS after the offset).
The functional axes are also measured from the IMUs (ergocap's calibration and
kinematics of the bundled functional trials) and compared with the optical ones.
Prints ONE JSON line; writes ``reduced_arm_drinking.png``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import REPO, SHARED, emit, machine  # noqa: E402
from _reduced_arm import build_subject_arm, fit_trial  # noqa: E402

from ergocap.kinematics.reduced_arm import DOFS, functional_axes  # noqa: E402

ROOT = SHARED / "data" / "upperlimb_imu_optical"


def imu_axes(work: Path) -> dict:
    """Functional axes from the IMUs: ergocap's calibration and kinematics of the bundled functional trials."""
    from _muscles import drinking_angles

    from ergocap.body import build_body_model
    from ergocap.calibration import BodyCalibration
    from ergocap.io import load_suit, read_trial
    from ergocap.kinematics import compute_kinematics

    drinking_angles(work)  # writes work/calibration.json (as examples/upperlimb_imu_optical/run.sh)
    ex = REPO / "examples" / "upperlimb_imu_optical"
    suit = load_suit(ex / "suit.toml")
    cal = BodyCalibration.load(work / "calibration.json")
    body = build_body_model(suit.segments, 1.75)
    files = {"elbow_flexion": "02_eFlexCali", "elbow_pronation": "03_eProCali", "wrist_flexion": "04_wFlexCali",
             "wrist_deviation": "05_wDevCali"}
    pairs = {"elbow_flexion": ("right_upper_arm", "right_forearm"), "elbow_pronation": ("right_upper_arm", "right_forearm"),
             "wrist_flexion": ("right_forearm", "right_hand"), "wrist_deviation": ("right_forearm", "right_hand")}
    trials = {}
    for mv, (p, c) in pairs.items():
        kin = compute_kinematics(read_trial(ex / "trials" / files[mv]), suit, cal, body)
        seg = list(kin.segments)
        trials[mv] = (kin.q_VCS_BCS[:, seg.index(p)], kin.q_VCS_BCS[:, seg.index(c)])
    axes, quality = functional_axes(trials)
    return {"axes": {k: v.tolist() for k, v in axes.items()}, "quality": quality}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--img", type=Path, default=REPO / "docs" / "img")
    ap.add_argument("--work", type=Path)
    a = ap.parse_args()
    import tempfile

    work = a.work or Path(tempfile.mkdtemp(prefix="ergocap_reduced_arm_"))
    arm, used = build_subject_arm(ROOT)
    out = {"benchmark": "validate_reduced_arm", "machine": machine(), "arm": arm.to_dict(), "trials": {}}
    names = [f"{j}_{d}" for j, d in DOFS]
    for n in range(11, 19):
        t0 = time.perf_counter()
        f, q_isb, tr = fit_trial(arm, ROOT, n)
        dt = time.perf_counter() - t0
        d = np.degrees(f.q - q_isb)
        off = np.nanmean(d, axis=0)
        ok = np.isfinite(f.residual_rms_m)
        out["trials"][tr.name] = {
            "frames": int(ok.sum()), "ms_per_frame": 1e3 * dt / max(int(ok.sum()), 1),
            "residual_rms_mm": {"median": float(1e3 * np.nanmedian(f.residual_rms_m)),
                                "rms": float(1e3 * np.sqrt(np.nanmean(f.residual_rms_m ** 2))),
                                "p95": float(1e3 * np.nanpercentile(f.residual_rms_m, 95))},
            "vs_isb_deg": {k: {"offset": float(off[i]), "rms": float(np.sqrt(np.nanmean(d[:, i] ** 2))),
                               "rms_after_offset": float(np.sqrt(np.nanmean((d[:, i] - off[i]) ** 2)))}
                           for i, k in enumerate(names)},
            "at_bound_share": float(np.mean(f.at_bound[ok])),
            "in_sample": tr.name in [u["trial"] for u in used.values()],
        }
        if n == 18:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt

            fig, axes = plt.subplots(7, 1, figsize=(9, 11), sharex=True)
            for i, ax in enumerate(axes):
                ax.plot(tr.optical.time_s, np.degrees(q_isb[:, i]), lw=2.5, color="#bbbbbb", label="ISB (markers)")
                ax.plot(tr.optical.time_s, np.degrees(f.q[:, i]), lw=1, color="#1f5fa8", label="reduced 7-DoF arm")
                ax.set_ylabel(names[i].replace("_", "\n"), fontsize=7)
                ax.grid(alpha=0.3)
            axes[0].legend(fontsize=7)
            axes[0].set_title(f"18_drinking: reduced arm fitted to 9 cluster markers (residual median "
                              f"{1e3 * np.nanmedian(f.residual_rms_m):.1f} mm) vs ISB angles", fontsize=9)
            axes[-1].set_xlabel("time (s)")
            fig.tight_layout()
            a.img.mkdir(parents=True, exist_ok=True)
            fig.savefig(a.img / "reduced_arm_drinking.png", dpi=80)
            plt.close(fig)
    try:
        ia = imu_axes(work)
        opt = arm.axes
        ia["angle_to_optical_deg"] = {k: float(np.degrees(np.arccos(np.clip(np.dot(v, opt[k]), -1, 1))))
                                      for k, v in ia["axes"].items()}
        out["imu_axes"] = ia
    except Exception as e:  # the comparison is a diagnostic; its absence must not hide the rest
        out["imu_axes"] = {"error": repr(e)}
    emit(out)


if __name__ == "__main__":
    main()
