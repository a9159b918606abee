"""Figures of the cobot simulation: Fig. 5 of the thesis (τ_null per joint and the distance
over time), the end-effector drift of each projector, and Fig. 4-like scenes (robot,
skeleton, least-distance segment). Matplotlib, headless (Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from .panda import PandaModel
from .sim import SimResult

__all__ = ["plot_fig5", "plot_drift", "plot_scenes"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_fig5(res: SimResult, path: str | Path) -> Path:
    """τ_null of the seven joints and the estimated distance over time (thesis Fig. 5)."""
    plt = _plt()
    t = res.time_s
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, constrained_layout=True)
    for j in range(7):
        a1.plot(t, res.tau_null[:, j], lw=1.3, label=f"joint {j + 1}")
    a1.set_ylabel("τ_null (N·m)")
    a1.legend(ncol=4, fontsize=8, loc="upper left")
    a1.grid(alpha=0.3)
    a1.set_title(f"Null-space command ({res.config.controller.nullspace.projector} projector) and distance")
    a2.plot(t, res.distance_m, lw=1.6, label="least distance w (controller estimate)")
    a2.plot(t, res.static_distance_m, "--", lw=1.0, color="0.4", label="w if the robot had not moved")
    ns = res.config.controller.nullspace
    a2.axhline(ns.w_mid, color="tab:red", lw=0.8, ls=":", label=f"w_mid = {ns.w_mid} m")
    a2.axhline(0.7, color="tab:orange", lw=0.8, ls=":", label="0.7 m")
    a2.set_ylabel("distance (m)")
    a2.set_xlabel("time (s)")
    ax = a2.twinx()
    ax.plot(t, res.gain, color="tab:green", lw=0.9, alpha=0.7)
    ax.set_ylabel("gain k (N)", color="tab:green")
    a2.legend(fontsize=8, loc="upper right")
    a2.grid(alpha=0.3)
    return _save(fig, path)


def plot_drift(results: Sequence[SimResult], path: str | Path) -> Path:
    """End-effector position drift over time, one line per run (projector)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.4), constrained_layout=True)
    for r in results:
        drift = np.linalg.norm(r.ee_m - r.ee_m[0], axis=1) * 1e3
        ax.plot(r.time_s, drift, lw=1.3, label=f"{r.config.controller.nullspace.projector} "
                f"(max {drift.max():.2f} mm)")
    ax.set_yscale("symlog", linthresh=0.01)
    ax.set_ylabel("|p_EE(t) − p_EE(0)| (mm)")
    ax.set_xlabel("time (s)")
    ax.set_title("End-effector drift caused by the avoidance torque (left hand holding the handle)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_scenes(res: SimResult, path: str | Path, times_s: Sequence[float] | None = None,
                panda: PandaModel | None = None) -> Path:
    """Robot, skeleton and least-distance segment at three instants (thesis Fig. 4, RViz view)."""
    plt = _plt()
    panda = panda or PandaModel()
    s = res.config.script
    times_s = times_s or (s.rest_s * 0.5, s.rest_s + s.reach_s * 0.6, s.rest_s + s.reach_s + s.hold_s * 0.5)
    fig = plt.figure(figsize=(12, 4.4), constrained_layout=True)
    for k, ts in enumerate(times_s):
        i = min(int(round(ts / res.config.dt_s)), len(res.time_s) - 1)
        ax = fig.add_subplot(1, len(times_s), k + 1, projection="3d")
        chain = np.vstack([[0.0, 0.0, 0.0], panda.joint_origins(res.q[i])])
        ax.plot(*chain.T, "-o", color="0.35", lw=4, ms=3, label="robot (joint origins)")
        seg = res.robot_points[i]
        ax.plot(*seg.T, "-", color="tab:blue", lw=2, label="robot segments j2–j4–j6")
        P = res.human_points_RCS[i]
        for a, b in res.human_bones:
            if np.isfinite(P[[a, b]]).all():
                ax.plot(*P[[a, b]].T, "-", color="tab:red", lw=2.5)
        if np.isfinite(res.robot_witness[i]).all():
            w = np.stack([res.robot_witness[i], res.human_witness[i]])
            ax.plot(*w.T, "-", color="gold", lw=3, label=f"least distance {res.distance_m[i]:.2f} m")
        ax.set_title(f"t = {res.time_s[i]:.1f} s")
        ax.set_xlim(-0.2, 1.1)
        ax.set_ylim(-0.45, 0.85)
        ax.set_zlim(-0.4, 0.9)
        ax.set_box_aspect((1.3, 1.3, 1.3))
        ax.view_init(elev=22, azim=-125)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.legend(fontsize=7, loc="upper left")
    return _save(fig, path)


def _save(fig, path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return p
