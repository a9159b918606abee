#!/usr/bin/env python3
"""An 8-hour shift of a full 17-IMU suit through calibration + kinematics, in bounded memory.

    python benchmarks/shift_8h.py [--hours 8] [--chunk-s 60] [--no-peer] [--tracemalloc]

Synthetic data (``_synthetic.SyntheticSuit``): 17 IMUs at 100 Hz, smooth random joint
motion composed down the body tree, random sensor mountings and fusion heading, an
N-pose for the first 5 s. 8 h = 2 880 000 frames, generated and processed chunk by chunk
(``--chunk-s``, 60 s = 6000 frames by default) and discarded after a running check, so
memory stays bounded by one chunk.

Timed: the static N-pose calibration (0-4 s) once, then ``compute_kinematics`` on every
chunk; generating the data is timed separately and not counted. Reported: frames per CPU
second and per wall second of the pipeline, the real-time factor (frames/s over 100 Hz),
peak resident memory (``ru_maxrss``; ``--tracemalloc`` adds the Python-traced peak, at
some speed cost), and a correctness check against the simulated truth (segment
orientation error, which should be at the 0.2° sensor-noise level).

Peer: OpenSense (``shared/tools/opensense_peer.py``) on the real 8-IMU walking trial in
the same run: ``ratio`` = our frames per CPU second here (17 IMUs) / OpenSense's there
(8 IMUs), and the CPU hours OpenSense would need for the shift at that rate.
Prints ONE JSON line.
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import emit, machine, run_opensense_peer  # noqa: E402
from _synthetic import SyntheticSuit  # noqa: E402


def maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=8.0)
    ap.add_argument("--chunk-s", type=float, default=60.0)
    ap.add_argument("--rate-hz", type=float, default=100.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-peer", action="store_true")
    ap.add_argument("--tracemalloc", action="store_true", help="also report the tracemalloc peak (slower)")
    a = ap.parse_args(argv)

    from ergocap.body.model import FULL_SUIT, build_body_model
    from ergocap.calibration import calibrate
    from ergocap.kinematics import compute_kinematics
    from ergocap.rotations import angle, conjugate, multiply

    rss0 = maxrss_mb()
    if a.tracemalloc:
        tracemalloc.start()
    sim = SyntheticSuit(segments=FULL_SUIT, rate_hz=a.rate_hz, seed=a.seed)
    suit = sim.suit()
    body = build_body_model(FULL_SUIT)
    duration_s = a.hours * 3600.0
    total = int(round(duration_s * a.rate_hz))

    gen_cpu = 0.0
    c0 = time.process_time()
    static = sim.recording(0.0, int(4.0 * a.rate_hz))
    gen_cpu += time.process_time() - c0

    cpu0, wall0 = time.process_time(), time.perf_counter()
    cal = calibrate(suit, {"npose": static}, body=body)
    cal_cpu = time.process_time() - cpu0
    pipe_cpu, pipe_wall = cal_cpu, time.perf_counter() - wall0

    frames, chunks = 0, 0
    err_max_deg, err_sq, err_n = 0.0, 0.0, 0
    angle_sum = None
    it = sim.chunks(duration_s, a.chunk_s)
    while True:
        c0 = time.process_time()
        rec = next(it, None)
        gen_cpu += time.process_time() - c0
        if rec is None:
            break
        c0, w0 = time.process_time(), time.perf_counter()
        res = compute_kinematics(rec, suit, cal, body)
        pipe_cpu += time.process_time() - c0
        pipe_wall += time.perf_counter() - w0
        frames += rec.n_samples
        chunks += 1
        s = np.nansum(res.angles_rad, axis=0)
        angle_sum = s if angle_sum is None else angle_sum + s
        if chunks == 1 or chunks % 60 == 0:  # check against the truth once per simulated hour (untimed)
            truth, _ = sim.truth(rec.time_s)
            idx = [sim.segments.index(x) for x in res.segments]
            e = np.degrees(angle(multiply(conjugate(truth[:, idx]), res.q_VCS_BCS)))
            err_max_deg = max(err_max_deg, float(np.nanmax(e)))
            err_sq += float(np.nansum(e ** 2))
            err_n += int(np.isfinite(e).sum())
        del rec, res
    traced_peak = None
    if a.tracemalloc:
        traced_peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
        tracemalloc.stop()

    out = {
        "benchmark": "shift_8h",
        "imus": len(FULL_SUIT),
        "rate_hz": a.rate_hz,
        "hours": a.hours,
        "frames": frames,
        "frames_expected": total,
        "chunk_frames": int(round(a.chunk_s * a.rate_hz)),
        "chunks": chunks,
        "frames_per_cpu_s": frames / pipe_cpu,
        "frames_per_wall_s": frames / pipe_wall,
        "realtime_factor": frames / pipe_wall / a.rate_hz,
        "pipeline_cpu_s": pipe_cpu,
        "pipeline_wall_s": pipe_wall,
        "calibration_cpu_s": cal_cpu,
        "generation_cpu_s": gen_cpu,
        "peak_rss_mb": maxrss_mb(),
        "rss_before_mb": rss0,
        "tracemalloc_peak_mb": traced_peak,
        "check_segment_error_deg": {"rms": float(np.sqrt(err_sq / max(err_n, 1))), "max": err_max_deg,
                                    "sensor_noise_deg": sim.noise_deg},
        "angles_checksum": float(np.sum(angle_sum)) if angle_sum is not None else None,
        "machine": machine(),
    }
    if a.no_peer:
        res, reason = None, "--no-peer given"
    else:
        with tempfile.TemporaryDirectory(prefix="opensense_peer_") as tmp:
            res, reason = run_opensense_peer(tmp)
    if res is None:
        out.update({"opensense_frames_per_cpu_s": None, "ratio": None, "opensense_cpu_h_for_shift": None,
                    "peer_skipped": reason})
        print(f"shift_8h: OpenSense peer not run: {reason}", file=sys.stderr)
    else:
        out.update({
            "opensense_frames_per_cpu_s": res["frames_per_cpu_s"],
            "opensense_imus": res["imus"],
            "ratio": out["frames_per_cpu_s"] / res["frames_per_cpu_s"],
            "opensense_cpu_h_for_shift": total / res["frames_per_cpu_s"] / 3600.0,
            "peer_note": "OpenSense on the real 8-IMU walking trial; ours on 17 synthetic IMUs",
        })
    emit(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
