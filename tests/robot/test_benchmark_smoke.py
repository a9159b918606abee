"""Smoke run of benchmarks/cobot_cycle.py: tiny, checks the JSON and that both ways agree (not speed)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "cobot_cycle.py"


def test_cobot_cycle_benchmark_runs_and_agrees():
    res = subprocess.run([sys.executable, str(BENCH), "--cycles", "400", "--peer-cycles", "200", "--warmup", "600"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
    assert len(lines) == 1
    r = json.loads(lines[0])
    assert r["compiled"] and r["max_tau_difference_Nm"] < 1e-9 and r["tau_null_max_Nm"] > 1e-3
    assert r["ours_us"]["p50"] > 0 and r["plain_numpy_us"]["p50"] > 0
    assert set(r["components_us"]) >= {"numpy_pinv_6x7", "cholesky_projector", "null_vector_projector"}
