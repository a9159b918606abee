#!/usr/bin/env python3
"""Sensitivity of muscle activity to muscle parameters (thesis 3.3.4): the LSI/OSI tables.

    python benchmarks/muscles_sensitivity.py [--rate-hz 20] [--json out.json]

MyoArm on the bundled drinking trial with the 0.3 kg cup (resampled to ``--rate-hz``,
the thesis's AnyBody rate was 20 Hz), static optimisation Σa². Maximal isometric force
and optimal fibre length of each shoulder/arm muscle the thesis studied and MyoArm has
(no trapezius in MyoArm: its scapula follows the humerus by constraints) perturbed by
−10 … +10 % in 2.5 % steps, one at a time. Prints ONE JSON line (per-muscle LSI and
OSI per parameter, the means, the moment change) and, with ``--markdown``, the table
for docs/muscles.md.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import emit, machine  # noqa: E402
from _muscles import CUP_POSE, CUP_WRENCH, drinking_angles  # noqa: E402

from ergocap.muscles import hand_loads, load_model, read_motion, sensitivity  # noqa: E402
from ergocap.muscles.motion import CoordinateMotion  # noqa: E402

#: The thesis's 11 bundles → MyoArm's muscles (None: not in MyoArm).
THESIS_MUSCLES = {
    "infraspinatus": "INFSP", "deltoideus anterior": "DELT1", "deltoideus lateral": "DELT2",
    "pectoralis major clavicular": "PECM1", "biceps brachii caput breve": "BICshort",
    "biceps brachii caput longum": "BIClong", "trapezius scapular": None, "supraspinatus": "SUPSP",
    "deltoideus posterior": "DELT3", "trapezius clavicular": None, "pectoralis major thoracic": "PECM2",
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate-hz", type=float, default=20.0)
    ap.add_argument("--work", type=Path)
    ap.add_argument("--markdown", action="store_true")
    a = ap.parse_args()
    work = a.work or Path(tempfile.mkdtemp(prefix="ergocap_muscles_"))
    arm = load_model("myoarm")
    mo = read_motion(drinking_angles(work))
    mc = arm.coordinates(mo)
    step = max(1, int(round(1.0 / (a.rate_hz * float(np.median(np.diff(mc.time_s)))))))
    # Smooth at the full rate, then keep every step-th frame (the derivatives stay those of the full take).
    from ergocap.muscles.motion import smooth_derivatives

    q, qd, qdd = smooth_derivatives(mc.time_s, mc.q)
    keep = np.arange(0, mc.time_s.size, step)
    sub = CoordinateMotion(mc.time_s[keep], mc.names, q[keep], "myoarm", dict(mc.source))
    loads, _ = hand_loads(mc.time_s, CUP_WRENCH, CUP_POSE)
    loads = [loads[k] for k in keep]
    ok = [k for k, ld in enumerate(loads) if ld is not None and np.isfinite(sub.q[k]).all()]
    sub = CoordinateMotion(sub.time_s[ok], sub.names, sub.q[ok], "myoarm", sub.source)
    der = (q[keep][ok], qd[keep][ok], qdd[keep][ok])
    loads = [loads[k] for k in ok]
    muscles = [m for m in THESIS_MUSCLES.values() if m is not None]
    t0 = time.perf_counter()
    res = sensitivity(arm, sub, muscles, loads=loads, derivatives=der)
    dt = time.perf_counter() - t0
    out = {"benchmark": "muscles_sensitivity", "machine": machine(), "model": arm.name, "frames": int(sub.time_s.size),
           "rate_hz": a.rate_hz, "seconds": dt, **res.to_dict(),
           "thesis": {"muscles": list(THESIS_MUSCLES), "missing_in_myoarm": [k for k, v in THESIS_MUSCLES.items() if v is None],
                      "anybody_mean_lsi_pct": 144, "anybody_mean_osi_pct": 178,
                      "carbone2016_mean_lsi_pct": {"fibre_length": 13.93, "max_force": 23.08}}}
    emit(out)
    if a.markdown:
        inv = {v: k for k, v in THESIS_MUSCLES.items() if v}
        print("| thesis muscle | MyoArm | RMS activation | LSI F0 % | OSI F0 % | LSI L0 % | OSI L0 % |")
        print("|---|---|---|---|---|---|---|")
        for m in muscles:
            print(f"| {inv[m]} | {m} | {res.nominal_rms[m]:.3f} | {res.lsi_pct['max_force'][m]:.1f} | "
                  f"{res.osi_pct['max_force'][m]:.1f} | {res.lsi_pct['fibre_length'][m]:.1f} | "
                  f"{res.osi_pct['fibre_length'][m]:.1f} |")
        mean = res.mean()
        print(f"| **mean** | | | {mean['lsi_pct']['max_force']:.1f} | {mean['osi_pct']['max_force']:.1f} | "
              f"{mean['lsi_pct']['fibre_length']:.1f} | {mean['osi_pct']['fibre_length']:.1f} |")


if __name__ == "__main__":
    main()
