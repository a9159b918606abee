"""The libfranka client against franka-sim (the real Franka protocol, a simulated robot).

benchmarks/cobot_franka_sim.sh builds franka-sim's own venv from PyPI (it pins numpy 1.26
and mujoco < 3.3; ~40 s the first time, cached in build/franka-sim) and runs server and
client in a loopback-only network namespace (the server listens on all addresses). The
client brings the robot to the test's posture, then runs the null-space controller with a
virtual hand on the handle while the simulated suit reaches for the elbow; the suit
stream stops before the end.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "benchmarks" / "cobot_franka_sim.sh"
PEER = Path(os.environ.get("ERGOCAP_FRANKA_SIM_DIR", REPO / "build" / "franka-sim"))
#: Runs allowed when the host starves the suit stream (see the fixture).
_ATTEMPTS = 2


@pytest.fixture(scope="module")
def report():
    assert shutil.which("unshare") and shutil.which("ip"), "the test needs unshare and ip (util-linux, iproute2)"
    subprocess.run(["bash", str(SCRIPT), "setup", str(PEER)], check=True, timeout=600)
    env = dict(os.environ, ERGOCAP=str(Path(sys.executable).with_name("ergocap")))
    for attempt in range(_ATTEMPTS):
        res = subprocess.run(["bash", str(SCRIPT), "run", str(PEER), "--source", "cobot-sim", "--duration-s", "6",
                              "--hand-stiffness", "600", "--stop-stream-after-s", "8"],
                             capture_output=True, text=True, timeout=300, env=env)
        assert res.returncode == 0, res.stderr[-2000:]
        rep = json.loads(res.stdout.strip().splitlines()[-1])
        # The stream stops once, so a healthy run trips once. More trips mean the host starved
        # the suit-stream process (seen at load average 9-16 on the two cores): the watchdog did
        # its job, but the run may not show the rest; it is run again, and the last run counts.
        if sum(e["kind"] == "tripped" for e in rep["watchdog"]) <= 1:
            break
        print(f"franka-sim run {attempt + 1}: the suit stream stalled ({rep['watchdog'][:3]}); running again")
    return rep, res.stderr


def test_holds_its_cycle(report):
    r, _ = report
    assert r["robot_errors"] is None
    assert r["cycles"] >= 5900  # 6 s of robot time at 1 kHz
    assert r["period_ms"]["p50"] == pytest.approx(1.0)
    # Measured 0-3 missed in most 6-10 s runs, 76 (1.3 %) in one at load average 4 (the two cores shared):
    # the bound leaves room for a loaded CI machine, not for a broken loop (that misses most).
    assert r["missed_cycles"] <= 0.05 * r["cycles"], (r["missed_cycles"], r["period_ms"], r["step_us"])


def test_null_space_torque_puts_no_wrench_on_the_end_effector(report):
    r, _ = report
    w = r["ee_wrench_from_tau_null"]
    assert r["tau_null_max_Nm"] > 1e-3 and r["gain_max"] > 1.0  # the arm came close: avoidance active
    assert w["samples"] > 5
    assert w["max_with_libfranka_J"] < 1e-9  # the robot's own Jacobian (zero_jacobian)
    assert w["max_with_pinocchio_J"] < 1e-9


def test_watchdog_trips_when_the_suit_stream_stops(report):
    r, err = report
    t = r["last_trip"]
    assert t is not None and 50.0 <= t["age_of_human_data_ms"] < 60.0
    assert t["alpha_zero_after_ms"] is not None and t["alpha_zero_after_ms"] <= 30.0  # 10 ms ramp + a slow cycle
    assert t["alpha_at_end"] == 0.0
    assert "watchdog tripped" in err
