"""Figures for the CLI (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..kinematics import KinematicsResult


def plot_angles(path: str | Path, res: KinematicsResult, title: str = "") -> None:
    """One panel per joint with its DOFs in degrees over time; gaps show as breaks."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # Group by "<side>_<joint>" (or "<joint>" for midline joints); DOF names may have several words.
    groups: dict[str, list[int]] = {}
    for i, n in enumerate(res.angle_names):
        key = "_".join(n.split("_")[:2]) if n.split("_")[0] in ("right", "left") else n.split("_")[0]
        groups.setdefault(key, []).append(i)
    fig, axes = plt.subplots(len(groups), 1, figsize=(10, 2.2 * len(groups)), sharex=True, squeeze=False)
    for ax, (key, idx) in zip(axes[:, 0], groups.items()):
        for i in idx:
            ax.plot(res.time_s, np.degrees(res.angles_rad[:, i]), lw=1, label=res.angle_names[i][len(key) + 1:])
        ax.set_ylabel(f"{key.replace('_', ' ')} (°)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1, 0].set_xlabel("time (s)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
