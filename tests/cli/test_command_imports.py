"""What ``calibrate-body`` and ``kinematics`` import (issue 15: a command imports only what it runs).

Not a timing test (``benchmarks/cli_walking_vs_opensense.py`` times them): the two README
commands run on the bundled Xsens excerpt in a fresh interpreter, which then lists the
modules it loaded. Each of these costs 0.03-0.3 CPU s per run and neither command uses
it: pydantic (typer's option coercion), the live engine and the ergonomic scorers (the
pipeline's default live configuration), scipy, pandas, pyarrow, numba.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
MT = REPO / "tests/fixtures/opensense_walking/xsens_mt_export"
SUIT = REPO / "examples/opensense_walking/suit.toml"
UNUSED = ("pydantic", "ergocap.live", "ergocap.ergonomics", "ergocap.service", "scipy", "pandas", "pyarrow", "numba")


def _run(argv: list[str], cwd: Path) -> set[str]:
    probe = ("import atexit, json, sys, runpy\n"
             "atexit.register(lambda: print('MODULES', json.dumps(sorted(sys.modules))))\n"
             f"sys.argv = ['ergocap'] + {argv!r}\n"
             "runpy.run_module('ergocap', run_name='__main__')\n")
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=cwd)
    assert r.returncode == 0, r.stderr
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("MODULES ")][-1]
    return set(json.loads(line[len("MODULES "):]))


def test_calibrate_body_and_kinematics_load_only_what_they_run(tmp_path):
    cal = tmp_path / "cal.json"
    mods = _run(["calibrate-body", str(SUIT), "--static", f"npose={MT}:0-1", "-o", str(cal)], tmp_path)
    assert cal.is_file() and "ergocap.calibration" in mods  # the probe saw the command run
    mods |= _run(["kinematics", str(MT), "--suit", str(SUIT), "--calibration", str(cal), "-o", str(tmp_path / "a.csv")],
                 tmp_path)
    assert (tmp_path / "a.csv").is_file() and "ergocap.kinematics.motion" in mods
    loaded = sorted(m for m in mods if m.split(".")[0] in UNUSED or any(m == u or m.startswith(u + ".") for u in UNUSED))
    assert not loaded, loaded[:10]


def test_the_live_configuration_is_still_there_when_asked_for(tmp_path):
    # The pipeline's default live configuration is made on first use, and it is the default.
    from dataclasses import replace

    from ergocap.live.config import LiveConfig
    from ergocap.pipeline import Pipeline

    p = Pipeline.from_files(SUIT)
    assert p.live_config == LiveConfig() and p.live_config is p.live_config
    given = replace(LiveConfig(), loads={"worker": "w", "max_age_s": 1.0})
    assert replace(p, live_config=given).live_config is given
    assert Pipeline.create(p.suit, live_config=given).live_config is given
