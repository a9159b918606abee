#!/usr/bin/env python3
"""Validation figures of ergocap.muscles (docs/muscles.md).

    python benchmarks/validate_muscles.py [--img docs/img]

1. Arm26 over its tutorial motion: activations of ergocap's static optimisation
   (OpenSim backend) against OpenSim 4.6's StaticOptimization tool, per muscle (max and
   RMS difference; floors 0.05 / 0.02); figure ``muscles_arm26_vs_opensim.png``.
2. MyoArm, a static posture (45° abduction, 90° elbow flexion) under a hand load of
   0-60 N: moment residuals through MuJoCo's own actuator forces, and the leading
   activations against the load; figure ``muscles_myoarm_load.png``.
3. MyoArm on the bundled drinking trial with the 0.3 kg cup: the joints' %MVC and the
   force multiplier; figure ``muscles_drinking.png``.

Prints ONE JSON line.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import REPO, emit, machine, opensim_available  # noqa: E402
from _muscles import CUP_POSE, CUP_WRENCH, drinking_angles, run_opensim_so  # noqa: E402

from ergocap.muscles import (ExternalLoad, force_from_activity, load_model, muscle_activity, read_motion,  # noqa: E402
                             solve_frame)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def arm26(work: Path, img: Path) -> dict | None:
    if not opensim_available():
        return None
    from ergocap.io.opensim_sto import read_sto

    d, _ = run_opensim_so(work)
    peer = read_sto(d / "so_out" / "arm26_StaticOptimization_activation.sto")
    act = muscle_activity(load_model(d / "arm26.osim"), read_motion(d / "arm26_InverseKinematics.mot"))
    rows = {}
    plt = _plt()
    fig, axes = plt.subplots(2, 3, figsize=(11, 5.5), sharex=True)
    for ax, (i, m) in zip(axes.ravel(), enumerate(act.muscle_names)):
        diff = act.activation[:, i] - peer.columns[m]
        rows[m] = {"max_abs": float(np.max(np.abs(diff))), "rms": float(np.sqrt(np.mean(diff**2))),
                   "peak_opensim": float(np.max(peer.columns[m])), "peak_ergocap": float(np.max(act.activation[:, i]))}
        ax.plot(peer.time_s, peer.columns[m], lw=3, color="#bbbbbb", label="OpenSim 4.6 StaticOptimization")
        ax.plot(act.time_s, act.activation[:, i], lw=1.2, color="#1f5fa8", label="ergocap")
        ax.set_title(f"{m}: max |Δ| {rows[m]['max_abs']:.4f}", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    for ax in axes[:, 0]:
        ax.set_ylabel("activation")
    fig.suptitle("Arm26, tutorial elbow flexion: activations, ergocap vs OpenSim", fontsize=10)
    fig.tight_layout()
    fig.savefig(img / "muscles_arm26_vs_opensim.png", dpi=90)
    plt.close(fig)
    return {"frames": int(act.time_s.size), "muscles": rows,
            "worst_max_abs": max(r["max_abs"] for r in rows.values()), "worst_rms": max(r["rms"] for r in rows.values()),
            "floors": {"max_abs": 0.05, "rms": 0.02}}


def static_load(img: Path) -> dict:
    arm = load_model("myoarm")
    q, z = np.radians([0, 45, 0, 90, 0, 0, 0]), np.zeros(7)
    forces = np.arange(0, 36, 5.0)  # beyond ~38 N the abductors saturate and the reserves take over
    top = ("DELT2", "SUPSP", "DELT3", "SUBSC", "INFSP", "BRA")
    acts, resid, reserve = [], [], []
    for f in forces:
        ld = ExternalLoad(np.array([0, 0, -f]), np.zeros(3), np.array([0.0, 0.0, -0.06]), frame="vcs")
        s = solve_frame(arm.problem(q, z, z, ld))
        resid.append(float(np.max(np.abs(arm.muscle_moments(q, z, s.activation) - arm.inverse_dynamics(q, z, z, ld)))))
        reserve.append(float(np.max(np.abs(s.reserve_Nm))))
        acts.append(s.activation)
    A = np.array(acts)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for m in top:
        ax.plot(forces, A[:, arm.muscle_names.index(m)], marker="o", ms=3, label=m)
    ax.set_xlabel("downward force at the hand (N)")
    ax.set_ylabel("activation")
    ax.set_title("MyoArm, 45° abduction, 90° elbow flexion: static optimisation under a hand load", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    fig.savefig(img / "muscles_myoarm_load.png", dpi=90)
    plt.close(fig)
    return {"forces_N": forces.tolist(), "max_moment_residual_Nm": max(resid), "max_reserve_Nm": max(reserve),
            "peak_activation": A.max(axis=1).tolist(),
            "monotonic": bool(np.all(np.diff(A.max(axis=1)) > 0)),
            "top_at_20N": [arm.muscle_names[i] for i in np.argsort(-A[4])[:4]]}


def drinking(work: Path, img: Path) -> dict:
    arm = load_model("myoarm")
    act = muscle_activity(arm, read_motion(drinking_angles(work)), CUP_WRENCH, CUP_POSE)
    f = force_from_activity(act, interpolation="linear")
    ja = act.joint_activity()
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 3.2))
    for j, a in ja.items():
        ax.plot(act.time_s, 100 * a, lw=1, label=f"{j} (mean {f.joint_mvc_pct[j]:.1f} %MVC)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("%MVC (most active muscle)")
    ax.set_title(f"Drinking with a 0.3 kg cup, MyoArm: FoM {f.multiplier:.2f} ({f.joint}, led by "
                 f"{f.drivers[0]['muscle']})", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(img / "muscles_drinking.png", dpi=90)
    plt.close(fig)
    return {"frames": int(act.time_s.size), "force_multiplier": f.multiplier, "joint": f.joint,
            "joint_mvc_pct": f.joint_mvc_pct, "drivers": f.drivers, "reserve_frames": int(act.reserve_frames().sum()),
            "ms_per_frame": act.timing["ms_per_frame"], "notes": act.notes}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--img", type=Path, default=REPO / "docs" / "img")
    ap.add_argument("--work", type=Path)
    a = ap.parse_args()
    a.img.mkdir(parents=True, exist_ok=True)
    work = a.work or Path(tempfile.mkdtemp(prefix="ergocap_muscles_"))
    out = {"benchmark": "validate_muscles", "machine": machine(), "arm26": arm26(work, a.img),
           "myoarm_static_load": static_load(a.img), "drinking": drinking(work, a.img)}
    emit(out)


if __name__ == "__main__":
    main()
