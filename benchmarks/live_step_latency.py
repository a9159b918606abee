#!/usr/bin/env python3
"""Latency of the per-frame live step (17 IMUs) against a naive per-frame loop of the batch function.

    python benchmarks/live_step_latency.py [--frames 10000] [--naive-frames 2000]

A synthetic 17-IMU stream at 100 Hz (``_synthetic.SyntheticSuit``) is calibrated on its
N-pose (0-4 s), then fed one frame at a time:

- ours: ``LiveKinematics(body, calibration).step(q_ECS_TRF)`` with a ``(17, 4)`` frame;
- the peer: the naive way to go live with a batch API, i.e. per frame a one-sample
  ``Recording`` and ``compute_kinematics(recording, suit, calibration, body)``.

Each call is timed with ``time.perf_counter_ns`` (wall clock: latency is what a stream
sees), after a warm-up; garbage collection stays on, as in a real process. Reported:
p50 / p90 / p99 / p99.9 / max in microseconds, the share of the 10 ms frame budget at
100 Hz, and ``ratio_p50`` / ``ratio_p99`` = naive / live. The live outputs are checked
against the batch result of the same frames (they share one kernel). Prints ONE JSON line.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import emit, machine, percentiles  # noqa: E402
from _synthetic import SyntheticSuit  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=10000, help="frames through the live step")
    ap.add_argument("--naive-frames", type=int, default=2000, help="frames through the naive batch loop")
    ap.add_argument("--warmup", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)

    from ergocap.body.model import FULL_SUIT, build_body_model
    from ergocap.calibration import calibrate
    from ergocap.io import Recording
    from ergocap.kinematics import LiveKinematics, compute_kinematics

    sim = SyntheticSuit(segments=FULL_SUIT, seed=a.seed)
    suit = sim.suit()
    body = build_body_model(FULL_SUIT)
    cal = calibrate(suit, {"npose": sim.recording(0.0, 400)}, body=body)
    n = a.warmup + max(a.frames, a.naive_frames)
    rec = sim.recording(10.0, n)  # moving frames, after the N-pose
    live = LiveKinematics(body, cal)
    cols = suit.match(rec)
    order = [cols[s] for s in live.segments]
    frames = np.ascontiguousarray(rec.quat[:, order])  # (n, 17, 4) in the live step's order

    clock = time.perf_counter_ns
    live_ns = np.empty(a.frames, dtype=np.int64)
    live_angles = np.empty((a.frames, len(live.model.angle_names)))
    for i in range(a.warmup):
        live.step(frames[i])
    for i in range(a.frames):
        f = frames[a.warmup + i]
        t0 = clock()
        _, ang, _ = live.step(f)
        live_ns[i] = clock() - t0
        live_angles[i] = ang

    ids, rate = rec.sensor_ids, rec.rate_hz
    one = rec.quat[:, None]  # (n, 1, S, 4) views
    naive_ns = np.empty(a.naive_frames, dtype=np.int64)
    for i in range(min(a.warmup, 100)):
        compute_kinematics(Recording(rec.time_s[i:i + 1], ids, one[i], rate), suit, cal, body)
    for i in range(a.naive_frames):
        j = a.warmup + i
        t0 = clock()
        compute_kinematics(Recording(rec.time_s[j:j + 1], ids, one[j], rate), suit, cal, body)
        naive_ns[i] = clock() - t0

    batch = compute_kinematics(rec, suit, cal, body)
    ref = batch.angles_rad[a.warmup:a.warmup + a.frames]
    live_us, naive_us = live_ns / 1e3, naive_ns / 1e3
    pl, pn = percentiles(live_us), percentiles(naive_us)
    out = {
        "benchmark": "live_step_latency",
        "imus": len(FULL_SUIT),
        "angles": len(live.model.angle_names),
        "frames": a.frames,
        "naive_frames": a.naive_frames,
        "live_us": {**pl, "max": float(live_us.max()), "mean": float(live_us.mean())},
        "naive_batch_per_frame_us": {**pn, "max": float(naive_us.max()), "mean": float(naive_us.mean())},
        "live_p50_us": pl["p50"],
        "live_p99_us": pl["p99"],
        "naive_p50_us": pn["p50"],
        "naive_p99_us": pn["p99"],
        "ratio_p50": pn["p50"] / pl["p50"],
        "ratio_p99": pn["p99"] / pl["p99"],
        "budget_100hz_share_p99": pl["p99"] / 10_000.0,
        "live_vs_batch_max_abs_diff_deg": float(np.degrees(np.nanmax(np.abs(live_angles - ref)))),
        "machine": machine(),
    }
    emit(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
