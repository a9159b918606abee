"""Shared helpers of the benchmarks: paths, machine description, CPU timing, the OpenSense peer.

Not part of the ergocap package: the benchmarks are scripts run from the repository
(``python benchmarks/<name>.py``), and this module is imported next to them.
"""

from __future__ import annotations

import importlib.util
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("ERGOCAP_SHARED", REPO.parent / "shared"))
WALKING = SHARED / "data" / "opensense_walking"
PEER_SCRIPT = SHARED / "tools" / "opensense_peer.py"
WALKING_SUIT = REPO / "examples" / "opensense_walking" / "suit.toml"


def machine() -> dict[str, Any]:
    """CPU model, logical CPUs and library versions, for the record next to every figure."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "ergocap": code_state(),
        "cpu": model,
        "nproc": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "platform": platform.platform(),
        "loadavg": _loadavg(),  # the machine may be shared: load at the time of the run
    }


def _loadavg() -> list[float] | None:
    try:
        return [float(x) for x in Path("/proc/loadavg").read_text().split()[:3]]
    except (OSError, ValueError):
        return None


def code_state() -> dict[str, Any]:
    """Which ergocap code was measured: its path, and the git commit with any uncommitted change in it."""
    import ergocap

    src = Path(ergocap.__file__).resolve().parent
    out: dict[str, Any] = {"version": ergocap.__version__, "path": str(src)}
    try:
        top = subprocess.run(["git", "-C", str(src), "rev-parse", "--show-toplevel"], capture_output=True, text=True, timeout=10)
        if top.returncode == 0:
            head = subprocess.run(["git", "-C", str(src), "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10)
            dirty = subprocess.run(["git", "-C", str(src), "status", "--porcelain", "--", "."], capture_output=True, text=True, timeout=10)
            out["commit"] = head.stdout.strip()
            out["uncommitted_changes"] = sorted(ln[3:] for ln in dirty.stdout.splitlines())
        else:
            snap = src.parents[1] / "COMMIT"  # a `git archive` snapshot made by run_all.sh
            out["commit"] = snap.read_text().strip() if snap.exists() else None
            out["uncommitted_changes"] = []
    except (OSError, subprocess.SubprocessError):
        out["commit"] = None
    return out


def cpu_time(fn: Callable[[], Any], repeat: int = 5) -> tuple[float, list[float], Any]:
    """Median CPU seconds of ``fn()`` over ``repeat`` runs (process time: all threads).

    Returns
    -------
    (median_s, all_s, last result)
    """
    times, out = [], None
    for _ in range(repeat):
        c0 = time.process_time()
        out = fn()
        times.append(time.process_time() - c0)
    return statistics.median(times), times, out


def opensim_available() -> bool:
    """Whether the optional ``opensim`` package (extra ``peer``) is importable."""
    return importlib.util.find_spec("opensim") is not None


def run_opensense_peer(out_dir: str | Path, t0: float | None = None, t1: float | None = None,
                       timeout_s: float = 1800.0) -> tuple[dict[str, Any] | None, str | None]:
    """Run ``shared/tools/opensense_peer.py`` in a child process with this interpreter.

    The peer measures the CPU time of ``IMUInverseKinematicsTool.run`` itself (reading,
    conversion and IMUPlacer excluded) and prints one JSON object.

    Returns
    -------
    (result, None) on success, (None, reason) when opensim is missing or the peer fails.
    """
    if not opensim_available():
        return None, "opensim is not installed (pip install 'ergocap[peer]' or pip install opensim); peer skipped"
    if not PEER_SCRIPT.exists():
        return None, f"peer script {PEER_SCRIPT} not found; peer skipped"
    cmd = [sys.executable, str(PEER_SCRIPT), str(out_dir)]
    if t0 is not None:
        cmd += ["--t0", str(t0)]
    if t1 is not None:
        cmd += ["--t1", str(t1)]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return None, f"peer did not finish within {timeout_s:.0f} s"
    for line in reversed(p.stdout.splitlines()):
        line = line.strip()
        if line.startswith("{"):
            try:
                return json.loads(line), None
            except json.JSONDecodeError:
                break
    tail = (p.stderr or p.stdout).strip().splitlines()[-3:]
    return None, f"peer exited with code {p.returncode} and no JSON result: {' | '.join(tail)}"


def read_mot(path: str | Path) -> tuple[np.ndarray, dict[str, np.ndarray], bool]:
    """Read an OpenSim .mot/.sto table of numbers.

    Returns
    -------
    time : (N,) array
    columns : dict of column name to (N,) array
    in_degrees : bool
        The header's ``inDegrees`` flag (OpenSense writes ``yes``).
    """
    lines = Path(path).read_text().splitlines()
    end = next(i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader")
    in_deg = any(ln.replace(" ", "").lower() == "indegrees=yes" for ln in lines[:end])
    names = lines[end + 1].split("\t")
    data = np.loadtxt(lines[end + 2:], ndmin=2)
    if data.shape[1] != len(names):
        raise ValueError(f"{path}: {len(names)} column names but {data.shape[1]} columns of numbers")
    cols = {n: data[:, j] for j, n in enumerate(names)}
    return cols.pop("time"), cols, in_deg


def percentiles(x: np.ndarray, qs: tuple[float, ...] = (50, 90, 99, 99.9)) -> dict[str, float]:
    """``{"p50": …}`` of an array (same unit as the array)."""
    return {f"p{q:g}": float(np.percentile(x, q)) for q in qs}


def emit(result: dict[str, Any]) -> None:
    """Print the one JSON line a benchmark reports (NaN becomes null)."""

    def clean(v: Any) -> Any:
        if isinstance(v, float) and not np.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        if isinstance(v, np.generic):
            return clean(v.item())
        return v

    print(json.dumps(clean(result)), flush=True)
