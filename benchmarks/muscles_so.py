#!/usr/bin/env python3
"""Speed of the static optimisation: ms per frame on MyoArm, against SLSQP and OpenSim's StaticOptimization.

    python benchmarks/muscles_so.py [--slsqp-frames 300] [--repeat 3]

- ergocap on MyoArm: the bundled drinking trial (2999 frames at 120 Hz, 63 muscles, 7
  coordinates, the 0.3 kg cup's wrench): the whole frame (MuJoCo inverse dynamics,
  muscle gains, moment arms, then the warm-started dual active-set solve), and the
  solve alone on the stored problems. Wall time per frame, median over repeats, each
  repeat a full pass; the per-frame distribution of the solve alone.
- peer 1, same problems, another method: scipy's SLSQP (the generic NLP route, started
  from the previous frame's solution) on ``--slsqp-frames`` frames.
- peer 2, another engine: OpenSim 4.6's own StaticOptimization tool (AnalyzeTool) on
  Arm26's 121 frames against ergocap's OpenSim backend on the same model and frames
  (both call OpenSim per frame; ergocap's solver replaces IPOPT).

Prints ONE JSON line.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import emit, machine, opensim_available  # noqa: E402
from _muscles import CUP_POSE, CUP_WRENCH, drinking_angles, run_opensim_so  # noqa: E402

from ergocap.muscles import hand_loads, load_model, read_motion, solve_frame  # noqa: E402
from ergocap.muscles.motion import smooth_derivatives  # noqa: E402


def myoarm(work: Path, repeat: int, slsqp_frames: int) -> dict:
    from scipy.optimize import minimize

    arm = load_model("myoarm")
    mc = arm.coordinates(read_motion(drinking_angles(work)))
    q, qd, qdd = smooth_derivatives(mc.time_s, mc.q)
    loads, _ = hand_loads(mc.time_s, CUP_WRENCH, CUP_POSE)
    frames = [k for k in range(len(q)) if np.isfinite(q[k]).all() and loads[k] is not None]
    full, problems = [], []
    for _ in range(repeat):
        lam, probs = None, []
        t0 = time.perf_counter()
        for k in frames:
            p = arm.problem(q[k], qd[k], qdd[k], loads[k])
            lam = solve_frame(p, warm=lam).multipliers
            probs.append(p)
        full.append((time.perf_counter() - t0) / len(frames))
        problems = probs
    per, sols, iters = [], [], []
    for _ in range(repeat):
        lam, times = None, []
        for p in problems:
            t0 = time.perf_counter()
            s = solve_frame(p, warm=lam)
            times.append(time.perf_counter() - t0)
            lam = s.multipliers
            if len(sols) < len(problems):
                sols.append(s.activation)
                iters.append(s.iterations)
        per.append(times)
    solve_ms = [1e3 * statistics.median(t) for t in per]
    dist = 1e3 * np.array(per[int(np.argmin(solve_ms))])
    # SLSQP on the first frames, warm-started from its previous solution.
    n = min(slsqp_frames, len(problems))
    x = np.full(len(arm.muscle_names), 0.05)
    t0 = time.perf_counter()
    dev, fails = 0.0, 0
    for k in range(n):
        p = problems[k]
        r = minimize(lambda a: a @ a, x, jac=lambda a: 2 * a, method="SLSQP", bounds=list(zip(p.lower, p.upper)),
                     constraints=[{"type": "eq", "fun": lambda a, p=p: p.A @ a - p.b, "jac": lambda a, p=p: p.A}],
                     options={"ftol": 1e-10, "maxiter": 500})
        fails += int(not r.success)
        x = r.x
        dev = max(dev, float(np.max(np.abs(r.x - sols[k]))))
    slsqp_ms = 1e3 * (time.perf_counter() - t0) / n
    return {"frames": len(frames), "muscles": len(arm.muscle_names), "coordinates": len(arm.coordinate_names),
            "ms_per_frame_full": 1e3 * statistics.median(full), "ms_per_frame_full_runs": [1e3 * v for v in full],
            "ms_per_frame_solve": statistics.median(solve_ms),
            "solve_ms_p50_p90_p99": [float(np.percentile(dist, v)) for v in (50, 90, 99)],
            "iterations_mean": float(np.mean(iters)), "iterations_max": int(np.max(iters)),
            "slsqp_frames": n, "slsqp_ms_per_frame": slsqp_ms, "slsqp_failures": fails,
            "slsqp_max_abs_activation_difference": dev,
            "shift_8h_at_60hz_min": 8 * 3600 * 60 * statistics.median(full) / 60}


def arm26(work: Path) -> dict | None:
    if not opensim_available():
        return None
    from ergocap.muscles import muscle_activity

    d, peer = run_opensim_so(work)
    t0 = time.perf_counter()
    model = load_model(d / "arm26.osim")
    act = muscle_activity(model, read_motion(d / "arm26_InverseKinematics.mot"))
    ours = time.perf_counter() - t0
    return {"frames": int(act.time_s.size), "opensim_staticoptimization_s": peer, "ergocap_s": ours,
            "ergocap_solve_ms_per_frame": act.timing["ms_per_frame"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--slsqp-frames", type=int, default=300)
    ap.add_argument("--work", type=Path)
    a = ap.parse_args()
    work = a.work or Path(tempfile.mkdtemp(prefix="ergocap_muscles_"))
    out = {"benchmark": "muscles_so", "machine": machine(), "myoarm": myoarm(work, a.repeat, a.slsqp_frames)}
    out["arm26"] = arm26(work)
    if out["arm26"] is None:
        out["peer_skipped"] = "opensim is not installed (pip install 'ergocap[opensim]')"
    out["floor_ms_per_frame"] = 2.0
    out["floor_met"] = out["myoarm"]["ms_per_frame_full"] <= 2.0
    emit(out)


if __name__ == "__main__":
    main()
