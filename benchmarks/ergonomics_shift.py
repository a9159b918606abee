#!/usr/bin/env python3
"""An 8-hour 17-IMU shift from joint angles to OCRA (posture stage, both limbs), RULA and REBA.

    python benchmarks/ergonomics_shift.py [--hours 8] [--chunk-s 60]

Synthetic joint angles of the full suit (the 17-IMU body model's 38 angles) at 100 Hz:
multi-sine motion per angle with 0.5° noise, with a 6 s work cycle on the arms so that the
elbow-movement detector has real movements to find. 8 h = 2 880 000 frames, generated and
processed chunk by chunk (60 s = 6000 frames) so memory stays bounded by one chunk.
Generation is timed apart and not counted. Timed, per chunk: the OCRA posture stage of
both limbs (``PostureExposure.update``), RULA and REBA for both sides
(``rula_scores``/``reba_scores``, every frame), plus the OCRA index and checklist at the
end. Floor: <= 60 s CPU on one core. Prints ONE JSON line.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import emit, machine  # noqa: E402

TASK = """
table_version = "iso11228-3:2007"
[shift]
hours_without_adequate_recovery = 2
[[tasks]]
name = "shift"
net_duration_min = 440
cycle_time_s = 6
[tasks.right]
technical_actions = 5
borg = 2
[tasks.left]
technical_actions = 3
borg = 1
"""


def angle_names() -> tuple[str, ...]:
    from ergocap.kinematics import JOINTS, dof_names

    out: list[str] = []
    for j in ("trunk", "neck"):
        out += dof_names(j, "")
    for side in ("right", "left"):
        for j in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle"):
            out += dof_names(j, side)
    assert all(n.split("_")[-1] for n in out) and JOINTS
    return tuple(out)


def chunk(names: tuple[str, ...], t: np.ndarray, rng_phase: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Angles (rad) at times ``t``: per angle, a 6 s work-cycle sine, a slow drift and 0.5° noise.

    The noise matters for the timing: it makes nearly every other sample a local extremum,
    the worst case of the elbow-movement detector's loop over extrema.
    """
    amp = np.full(len(names), 15.0)
    off = np.zeros(len(names))
    for i, n in enumerate(names):
        if n.endswith("elbow_flexion"):
            amp[i], off[i] = 45.0, 60.0
        elif n.endswith("shoulder_flexion"):
            amp[i], off[i] = 40.0, 35.0
        elif n.endswith("shoulder_abduction"):
            amp[i], off[i] = 20.0, 25.0
        elif n.endswith("knee_flexion"):
            amp[i], off[i] = 15.0, 15.0
    w = 2 * np.pi / 6.0
    x = off + amp * np.sin(w * t[:, None] + rng_phase) + 5.0 * np.sin(2 * np.pi * t[:, None] / 600.0 + rng_phase)
    return np.radians(x + rng.normal(0.0, 0.5, x.shape))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=8.0)
    ap.add_argument("--chunk-s", type=float, default=60.0)
    ap.add_argument("--rate-hz", type=float, default=100.0)
    a = ap.parse_args(argv)

    import tomllib

    from ergocap.ergonomics.ocra import PostureConfig, PostureExposure, compute_ocra, ocra_checklist
    from ergocap.ergonomics.reba import RebaConfig, reba_scores
    from ergocap.ergonomics.rula import RulaConfig, rula_scores
    from ergocap.ergonomics.task import task_from_dict

    names = angle_names()
    task = task_from_dict(tomllib.loads(TASK), "benchmark task")
    phase = np.random.default_rng(0).uniform(0, 2 * np.pi, len(names))
    noise = np.random.default_rng(1)
    total = int(round(a.hours * 3600 * a.rate_hz))
    n_chunk = int(round(a.chunk_s * a.rate_hz))
    stages = {s: PostureExposure(PostureConfig(s, names)) for s in ("right", "left")}
    hist = {f"{m}_{s}": np.zeros(16, dtype=np.int64) for m in ("rula", "reba") for s in ("right", "left")}
    cpu = {"ocra_posture": 0.0, "rula": 0.0, "reba": 0.0, "ocra_index": 0.0}
    gen_cpu, wall0 = 0.0, time.perf_counter()
    frames = 0
    for a0 in range(0, total, n_chunk):
        c0 = time.process_time()
        t = np.arange(a0, min(total, a0 + n_chunk)) / a.rate_hz
        x = chunk(names, t, phase, noise)
        gen_cpu += time.process_time() - c0
        c0 = time.process_time()
        for st in stages.values():
            st.update(x)
        c1 = time.process_time()
        for s in ("right", "left"):
            r = rula_scores(x, names, RulaConfig(side=s))
            hist[f"rula_{s}"] += np.bincount(r.score, minlength=16)[:16]
        c2 = time.process_time()
        for s in ("right", "left"):
            r = reba_scores(x, names, RebaConfig(side=s))
            hist[f"reba_{s}"] += np.bincount(r.score, minlength=16)[:16]
        c3 = time.process_time()
        cpu["ocra_posture"] += c1 - c0
        cpu["rula"] += c2 - c1
        cpu["reba"] += c3 - c2
        frames += t.size
    c0 = time.process_time()
    posture = {s: st.result() for s, st in stages.items()}
    ocra = compute_ocra(task, posture)
    ck = ocra_checklist(task, posture)
    cpu["ocra_index"] = time.process_time() - c0
    pipe = sum(cpu.values())
    out = {
        "benchmark": "ergonomics_shift",
        "imus": 17, "angles": len(names), "rate_hz": a.rate_hz, "hours": a.hours,
        "frames": frames, "chunk_frames": n_chunk,
        "pipeline_cpu_s": pipe, "cpu_s": cpu, "frames_per_cpu_s": frames / pipe,
        "generation_cpu_s": gen_cpu, "wall_s_total": time.perf_counter() - wall0,
        "floor_cpu_s": 60.0, "floor_met": pipe <= 60.0,
        "threads": {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")},
        "ocra": {s: {"ocra_index": r.ocra_index, "risk_band": r.risk_band, "posture_multiplier":
                     r.multipliers["posture_multiplier"], "driver": posture[s].driver} for s, r in ocra.items()},
        "checklist": {s: c["score"] for s, c in ck.items()},
        "rula_median": {s: int(np.searchsorted(np.cumsum(hist[f'rula_{s}'][1:]), frames / 2) + 1) for s in ("right", "left")},
        "reba_median": {s: int(np.searchsorted(np.cumsum(hist[f'reba_{s}'][1:]), frames / 2) + 1) for s in ("right", "left")},
        "machine": machine(),
    }
    emit(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
