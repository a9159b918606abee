"""Whole processes on opensense_walking: ``ergocap calibrate-body`` + ``ergocap kinematics`` against OpenSense's whole run.

    python benchmarks/cli_walking_vs_opensense.py [--repeat 5] [--peer-repeat 1] [--main /path/to/other/checkout]

Ours: the two README commands as child processes (``python -m ergocap ...``), CPU time of
each child (user + system, ``os.wait4``) and wall time, medians of ``--repeat`` runs (each
command's own median too); byte code cached (one warm-up run). ``--peer-repeat 0`` skips
OpenSense (its one run takes ~50-70 CPU s).
OpenSense: ``shared/tools/opensense_peer.py`` as a child process, the CPU time of the whole
process (import of opensim, reading the Xsens export, IMUPlacer, IMUInverseKinematicsTool)
and, from its JSON, the CPU time of the IK tool alone. ``--main DIR`` also times the two
commands with another checkout's ``src/`` (e.g. main before this work) in the same run.

Not the same method: ergocap composes each frame in closed form (Eq. 2, 14-16: two
quaternion products per segment and an Euler decomposition per joint, no iteration);
OpenSense solves an optimisation per frame (inverse kinematics: a weighted least-squares
fit of the model's coordinates to the IMU orientations, iterated to convergence). The
ratio is what a user pays for the joint angles of this trial either way, not a like-for-like
comparison of two solvers. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import PEER_SCRIPT, REPO, WALKING, WALKING_SUIT, emit, machine  # noqa: E402


def child(argv: list[str], env: dict[str, str], cwd: Path) -> tuple[float, float, str]:
    import subprocess

    t0 = time.perf_counter()
    p = subprocess.Popen(argv, env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    out = p.stdout.read()
    _, status, ru = os.wait4(p.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(argv)}: exit {os.waitstatus_to_exitcode(status)}")
    return time.perf_counter() - t0, ru.ru_utime + ru.ru_stime, out


def ours(src: Path, out: Path) -> tuple[float, float, float, float]:
    env = dict(os.environ, PYTHONPATH=str(src))
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # a user's install has its byte code cached
    py = sys.executable
    cal = out / "walk_cal.json"
    data = WALKING / "xsens_mt_export"
    w1, c1, _ = child([py, "-m", "ergocap", "calibrate-body", str(WALKING_SUIT), "--static", f"npose={data}:0-1",
                       "-o", str(cal)], env, REPO)
    w2, c2, _ = child([py, "-m", "ergocap", "kinematics", str(data), "--suit", str(WALKING_SUIT), "--calibration",
                       str(cal), "-o", str(out / "walk_angles.csv")], env, REPO)
    return w1 + w2, c1 + c2, c1, c2


def main() -> None:
    import json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--peer-repeat", type=int, default=1)
    ap.add_argument("--main", type=Path, default=None)
    a = ap.parse_args()
    sides = {"ours": REPO / "src"}
    if a.main is not None:
        sides["main"] = a.main.resolve() / "src"
    res: dict = {"benchmark": "cli_walking_vs_opensense", "repeat": a.repeat, "loadavg_start": os.getloadavg()}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        runs = {s: [] for s in sides}
        for s, src in sides.items():
            ours(src, tmp)  # warm-up: byte code
        for _ in range(a.repeat):
            for s, src in sides.items():
                runs[s].append(ours(src, tmp))
        for s, r in runs.items():
            res[s] = {"cpu_s_median": round(statistics.median(c for _, c, _, _ in r), 3),
                      "wall_s_median": round(statistics.median(w for w, _, _, _ in r), 3),
                      "calibrate_body_cpu_s_median": round(statistics.median(c for _, _, c, _ in r), 3),
                      "kinematics_cpu_s_median": round(statistics.median(c for _, _, _, c in r), 3),
                      "cpu_s_all": [round(c, 3) for _, c, _, _ in r]}
        peer = []
        for i in range(a.peer_repeat):
            w, c, out = child([sys.executable, str(PEER_SCRIPT), str(tmp / f"os{i}")], dict(os.environ), REPO)
            line = [ln for ln in out.splitlines() if ln.strip().startswith("{")][-1]
            peer.append((w, c, json.loads(line)))
    if not peer:
        res["loadavg_end"] = os.getloadavg()
        res["machine"] = machine()
        emit(res)
        return
    res["opensense"] = {"process_cpu_s_median": round(statistics.median(c for _, c, _ in peer), 2),
                        "process_wall_s_median": round(statistics.median(w for w, _, _ in peer), 2),
                        "ik_cpu_s": [p.get("cpu_s") for _, _, p in peer], "frames": peer[0][2].get("frames"),
                        "process_cpu_s_all": [round(c, 2) for _, c, _ in peer]}
    res["ratio_cpu"] = {s: round(res["opensense"]["process_cpu_s_median"] / res[s]["cpu_s_median"], 1) for s in sides}
    res["loadavg_end"] = os.getloadavg()
    res["machine"] = machine()
    emit(res)


if __name__ == "__main__":
    main()
