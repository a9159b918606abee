"""Shared inputs of the muscle benchmarks: the bundled drinking trial as joint angles, with its cup wrench."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from _common import REPO, SHARED

EX = REPO / "examples" / "upperlimb_imu_optical"
ARM26 = SHARED / "data" / "musculoskeletal" / "arm26"
CUP_WRENCH = EX / "cup_wrench.csv"
CUP_POSE = EX / "cup_pose.toml"


def drinking_angles(out_dir: Path) -> Path:
    """Calibrate the bundled 4-IMU arm and write the drinking trial's angles CSV (as examples/…/run.sh)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    cal, ang = out_dir / "calibration.json", out_dir / "drinking_angles.csv"
    if ang.exists():
        return ang
    t = EX / "trials"
    run = lambda *a: subprocess.run([sys.executable, "-m", "ergocap", *map(str, a)], check=True,  # noqa: E731
                                    capture_output=True, text=True)
    run("calibrate-body", EX / "suit.toml", "--static", f"npose={t / '01_N_cali'}:0-1",
        "--functional", f"elbow_flexion={t / '02_eFlexCali'}", "--functional", f"elbow_pronation={t / '03_eProCali'}",
        "--functional", f"wrist_flexion={t / '04_wFlexCali'}", "--functional", f"wrist_deviation={t / '05_wDevCali'}",
        "-o", cal)
    run("kinematics", t / "18_drinking", "--suit", EX / "suit.toml", "--calibration", cal, "-o", ang)
    return ang


def run_opensim_so(work: Path) -> tuple[Path, float]:
    """OpenSim's own StaticOptimization on Arm26 (the peer), in a writable copy; (folder, seconds of ``run()``)."""
    import os
    import shutil
    import time

    import opensim

    d = work / "arm26"
    shutil.copytree(ARM26, d, dirs_exist_ok=True)
    for f in d.iterdir():
        os.chmod(f, 0o644)  # the shared copy is read-only
    opensim.Logger.setLevelString("error")
    cwd = os.getcwd()
    try:
        os.chdir(d)  # setup_so.xml names its files relative to its folder
        tool = opensim.AnalyzeTool("setup_so.xml")
        t0 = time.perf_counter()
        tool.run()
        return d, time.perf_counter() - t0
    finally:
        os.chdir(cwd)
