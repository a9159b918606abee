"""The validation page's figures are what a user gets: the README's commands, scored.

``docs/validation.md``'s issue-9 table (``generated:heading_default``) comes from
``benchmarks/validate_upperlimb.py``, which calls the library stage by stage. A user runs
``examples/upperlimb_imu_optical/run.sh``'s ``calibrate-body`` and then ``ergocap kinematics``
on a take. Here both CLI commands run as processes and their CSV is scored against the
optical angles with the same comparison: every DOF of trials 13, 15 and 18 must match the
page to its printed precision, so neither path can drift from the other unnoticed.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ergocap.validation.upperlimb import TRIALS, evaluate_trial, load_trial, trial_lag

ROOT = Path(__file__).resolve().parents[2]
EX = ROOT / "examples" / "upperlimb_imu_optical"
DOFS = ("shoulder_flexion", "shoulder_abduction", "shoulder_rotation", "elbow_flexion", "elbow_pronation",
        "wrist_flexion", "wrist_deviation")


def _page_rmse() -> dict[int, list[float]]:
    text = (ROOT / "docs" / "validation.md").read_text()
    block = text.split("<!-- BEGIN generated:heading_default -->")[1].split("<!-- END generated:heading_default -->")[0]
    out = {}
    for line in block.splitlines():
        m = re.match(r"\| (1[1-8]) \|", line)
        if m:
            cells = line.strip("|").split("|")[1:8]
            out[int(m.group(1))] = [float(c.split("/")[0]) for c in cells]
    return out


def _ergocap(*args: str) -> None:
    r = subprocess.run([sys.executable, "-m", "ergocap", *args], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr


def _run_sh_calibrate_args() -> list[str]:
    """``calibrate-body``'s arguments as run.sh writes them (its trial folder substituted)."""
    text = (EX / "run.sh").read_text().replace("\\\n", " ")
    line = next(ln for ln in text.splitlines() if ln.strip().startswith("ergocap calibrate-body"))
    words = line.split()[2:]
    return [w.replace('"$here', str(EX)).replace('"$t', str(EX / "trials")).replace('"$out', "OUT").strip('"')
            for w in words]


@pytest.fixture(scope="module")
def calibration(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("readme_calibration")
    args = [a.replace("OUT", str(out)) for a in _run_sh_calibrate_args()]
    assert str(out / "calibration.json") in args
    _ergocap("calibrate-body", *args)
    return out / "calibration.json"


@pytest.mark.parametrize("number", [13, 15, 18])
def test_the_readme_commands_give_the_pages_figures(shared_data, calibration, tmp_path, number):
    cal = calibration
    root = shared_data / "upperlimb_imu_optical"
    csv = tmp_path / "angles.csv"
    _ergocap("kinematics", str(root / "trials" / TRIALS[number]), "--suit", str(EX / "suit.toml"),
             "--calibration", str(cal), "-o", str(csv))
    rows = np.genfromtxt(csv, delimiter=",", names=True)
    trial = load_trial(root, number)
    res = evaluate_trial(trial, {"cli": lambda rec: (rows["time_s"], {
        c[: -len("_deg")]: np.radians(rows[c]) for c in rows.dtype.names if c != "time_s"})}, trial_lag(trial))
    got = [round(float(np.degrees(res.comparisons["cli"][f"right_{d}"].rmse_rad)), 2) for d in DOFS]
    assert got == pytest.approx(_page_rmse()[number], abs=0.011), dict(zip(DOFS, got))
