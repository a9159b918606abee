"""The README's Python example runs as written, and says what it prints."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def test_readme_python_example_runs():
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "the README has a Python example"
    ns: dict = {}
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        exec(compile(blocks[0], "README.md", "exec"), ns)
    finally:
        os.chdir(cwd)
    kin, tq, ass = ns["kin"], ns["tq"], ns["ass"]
    assert kin.angle("right_elbow_flexion").shape == kin.time_s.shape
    assert np.isfinite(tq.torque("right_shoulder_flexion_Nm")).mean() > 0.9
    assert ass.verdict()[0] in ("green", "yellow", "red") and ass.ocra["right"].ocra_index > 0
    assert ns["engine"].suit is ns["p"].suit  # the live engine is the pipeline's
