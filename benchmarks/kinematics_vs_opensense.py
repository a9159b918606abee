#!/usr/bin/env python3
"""Speed of our calibration + kinematics against OpenSense on the same walking trial, in one run.

    python benchmarks/kinematics_vs_opensense.py [--repeat 21] [--peer-repeat 1] [--out DIR]

Both sides process the whole trial (2432 frames, 8 IMUs, 100 Hz) on this machine, in
this run:

- ours: static N-pose calibration on the standing start (0-2 s) + batch
  ``compute_kinematics`` of every frame; CPU time (``time.process_time``, all threads)
  of that, median of ``--repeat`` runs. Reading the files is timed separately and not
  counted (the peer's figure excludes it too). ``ours_kinematics_only_frames_per_cpu_s``
  is the like-for-like figure with the peer's (which times ``IMUInverseKinematicsTool.run``
  only, not its IMUPlacer); the headline ``ours_frames_per_cpu_s`` includes calibration.
- the peer: ``shared/tools/opensense_peer.py`` (OpenSim 4.6 IMUPlacer +
  IMUInverseKinematicsTool) in a child process, ``--peer-repeat`` times, median.

Prints ONE JSON line. ``ratio`` = ours / OpenSense frames per CPU second (floor 1000).
Without opensim the peer fields are null and ``peer_skipped`` says why.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import cpu_time, emit, machine, run_opensense_peer  # noqa: E402

RATIO_FLOOR = 1000.0


def measure_ours(repeat: int) -> dict:
    from _walking import STATIC_WINDOW_S, load_recording, load_suit, run_pipeline
    from ergocap.body.model import build_body_model
    from ergocap.calibration import calibrate
    from ergocap.kinematics import compute_kinematics

    c0 = time.process_time()
    rec = load_recording()
    read_cpu = time.process_time() - c0
    suit = load_suit()
    for _ in range(3):  # warm-up (imports, caches, page faults of the first allocations)
        run_pipeline(rec, suit)
    body = build_body_model(list(suit.segments))
    static = rec.window(*STATIC_WINDOW_S)
    full_s, full_all, _ = cpu_time(lambda: compute_kinematics(rec, suit, calibrate(suit, {"npose": static}, body=body), body), repeat)
    cal = calibrate(suit, {"npose": static}, body=body)
    kin_s, kin_all, _ = cpu_time(lambda: compute_kinematics(rec, suit, cal, body), repeat)
    n = rec.n_samples
    return {
        "frames": n,
        "imus": len(rec.sensor_ids),
        "ours_frames_per_cpu_s": n / full_s,
        "ours_cpu_s_median": full_s,
        "ours_cpu_s_all": [round(x, 5) for x in full_all],
        "ours_kinematics_only_frames_per_cpu_s": n / kin_s,
        "ours_kinematics_only_cpu_s_median": kin_s,
        "ours_read_cpu_s": read_cpu,
        "repeat": repeat,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=21, help="repetitions of our pipeline (median reported)")
    ap.add_argument("--peer-repeat", type=int, default=1, help="repetitions of the OpenSense peer (median)")
    ap.add_argument("--no-peer", action="store_true", help="skip the OpenSense peer")
    ap.add_argument("--out", type=Path, default=None, help="peer output folder (default: a temporary one)")
    a = ap.parse_args(argv)

    out: dict = {"benchmark": "kinematics_vs_opensense", "trial": "opensense_walking", "machine": machine()}
    try:
        out.update(measure_ours(a.repeat))
    except Exception as e:  # the benchmark reports what failed rather than a traceback only
        out.update({"ours_frames_per_cpu_s": None, "ours_error": f"{type(e).__name__}: {e}"})

    peer_runs, reason = [], None
    if a.no_peer:
        reason = "--no-peer given"
    else:
        for _ in range(max(1, a.peer_repeat)):
            with tempfile.TemporaryDirectory(prefix="opensense_peer_") as tmp:
                res, reason = run_opensense_peer(a.out or tmp)
            if res is None:
                break
            peer_runs.append(res)
    if peer_runs:
        fpc = statistics.median(r["frames_per_cpu_s"] for r in peer_runs)
        cpu = statistics.median(r["cpu_s"] for r in peer_runs)
        out.update({
            "opensense_frames_per_cpu_s": fpc,
            "opensense_cpu_s_median": cpu,
            "opensense_frames": peer_runs[0]["frames"],
            "opensense_version": peer_runs[0]["opensim"],
            "opensense_runs_frames_per_cpu_s": [r["frames_per_cpu_s"] for r in peer_runs],
            "opensense_orientation_error_deg_rms": peer_runs[0]["orientation_error_deg_rms"],
        })
    else:
        out.update({"opensense_frames_per_cpu_s": None, "opensense_cpu_s_median": None, "peer_skipped": reason})
        print(f"kinematics_vs_opensense: OpenSense peer not run: {reason}", file=sys.stderr)

    ours, peer = out.get("ours_frames_per_cpu_s"), out.get("opensense_frames_per_cpu_s")
    out["ratio"] = ours / peer if ours and peer else None
    kin = out.get("ours_kinematics_only_frames_per_cpu_s")
    out["ratio_kinematics_only"] = kin / peer if kin and peer else None
    out["ratio_floor"] = RATIO_FLOOR
    out["ratio_floor_met"] = None if out["ratio"] is None else bool(out["ratio"] >= RATIO_FLOOR)
    emit(out)
    return 0 if out.get("ours_frames_per_cpu_s") else 1


if __name__ == "__main__":
    sys.exit(main())
