#!/usr/bin/env python3
"""Throughput of the joint-loads stage (both arms with shoulder girdles) vs a naive per-frame loop.

    python benchmarks/loads_throughput.py [--frames 360000] [--naive-frames 3000] [--update-doc docs/performance.md]

A synthetic 100 Hz take of a 9-IMU upper body (chest, both shoulders, upper arms,
forearms, hands) swinging smoothly, with a bimanual handle load on both hands:

- batch: ``compute_loads`` on the whole take (Savitzky-Golay derivatives of the
  orientations and CoM positions, then the Newton-Euler kernel in 4096-frame chunks);
- kernel: ``solve`` alone on the whole take (derivatives given);
- naive: the same kernel called once per frame (what a per-frame loop of the batch
  function costs), and ``LoadsStream.update`` per frame (what the live stage runs: the
  batch filter and kernel, one frame at a time).

CPU time (process time), median of repeats. Prints ONE JSON line; ``--update-doc``
writes/replaces the ``## Joint loads`` section of the given markdown file.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import REPO, cpu_time, emit, machine  # noqa: E402

from ergocap.body import build_body_model  # noqa: E402
from ergocap.body.model import SEGMENTS  # noqa: E402
from ergocap.kinematics.motion import KinematicsResult  # noqa: E402
from ergocap.loads import (  # noqa: E402
    FtPose, HandMount, LoadsConfig, LoadsStream, WrenchSeries, build_loads_model, com_positions, compute_loads, solve,
)
from ergocap.rotations import conjugate, from_rotvec, multiply, rotate  # noqa: E402

SEGS = ["chest", "right_shoulder", "right_upper_arm", "right_forearm", "right_hand",
        "left_shoulder", "left_upper_arm", "left_forearm", "left_hand"]
RATE = 100.0


def synthetic(n: int, seed: int = 0):
    body = build_body_model(SEGS, 1.75)
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE
    q = np.empty((n, len(SEGS), 4))
    for k in range(len(SEGS)):
        f = rng.uniform(0.1, 0.8, 3)
        ph = rng.uniform(0, 2 * np.pi, 3)
        rv = 0.6 * np.sin(2 * np.pi * f * t[:, None] + ph) * (k > 0)
        q[:, k] = from_rotvec(rv)
    idx = {s: i for i, s in enumerate(SEGS)}
    pos = np.zeros((n, len(SEGS), 3))
    for k, s in enumerate(SEGS):
        p = body.parents[s]
        if p is not None:
            pos[:, k] = pos[:, idx[p]] + rotate(q[:, idx[p]], body.origin_offset_m[s])
    kin = KinematicsResult(t, tuple(SEGS), q, (), np.zeros((n, 0)), tuple(SEGMENTS[s].origin_joint for s in SEGS), pos,
                           np.ones((n, len(SEGS)), bool))
    w = np.zeros((n, 6))
    w[:, 2] = -30.0 + 5 * np.sin(t)
    pose = FtPose((HandMount("right", np.array([0, 0.03, -0.07]), np.array([1.0, 0, 0, 0]), 0.5),
                   HandMount("left", np.array([0, -0.03, -0.07]), np.array([1.0, 0, 0, 0]), 0.5)))
    return body, kin, WrenchSeries(t, w, {"path": "synthetic"}), pose


def _sg(stream: LoadsStream, x: np.ndarray, w: int, deriv: int) -> np.ndarray:
    """Centred Savitzky-Golay derivative of a whole array (the interior rows; edges left 0)."""
    out = np.zeros_like(x)
    h = w // 2
    out[h:x.shape[0] - h] = stream._fit(x, w, deriv, None)
    return out


def run(frames: int, naive_frames: int, repeat: int = 3) -> dict:
    body, kin, ws, pose = synthetic(frames)
    cfg = LoadsConfig(mass_kg=75)
    batch_s, _, res = cpu_time(lambda: compute_loads(kin, body, cfg, ws, pose), repeat=repeat)
    model = build_loads_model(body, cfg, pose)
    com = com_positions(model, kin.q_VCS_BCS, kin.positions_m, kin.point_names)
    W = ws.wrench
    # The kernel's inputs as the stream computes them: centred derivatives of the whole take.
    probe = LoadsStream(model, RATE, cfg.cutoff_hz)
    qs = probe._continuous(kin.q_VCS_BCS)
    w = probe.window
    om = 2.0 * multiply(conjugate(qs), _sg(probe, qs, w, 1))[..., 1:]
    al = 2.0 * multiply(conjugate(qs), _sg(probe, qs, w, 2))[..., 1:]
    acc = _sg(probe, com, w, 2)
    kernel_s, _, _ = cpu_time(lambda: [solve(model, qs[a:a + 4096], om[a:a + 4096], al[a:a + 4096],
                                             acc[a:a + 4096], W[a:a + 4096]) for a in range(0, frames, 4096)], repeat=repeat)
    m = min(naive_frames, frames)

    def naive():
        return np.array([solve(model, qs[i:i + 1], om[i:i + 1], al[i:i + 1], acc[i:i + 1], W[i:i + 1])[0][0]
                         for i in range(m)])

    naive_s, _, nv = cpu_time(naive, repeat=1)
    live = LoadsStream(model, RATE, cfg.cutoff_hz)
    t0 = time.process_time()
    for i in range(m):
        live.update(kin.q_VCS_BCS[i:i + 1], com[i:i + 1], None, W[i:i + 1])
    live_s = time.process_time() - t0
    h = w // 2  # compare where the centred fit applies (the edges use off-centre fits)
    agree = float(np.max(np.abs(nv[h:m - h] - res.torques_Nm[h:m - h])))  # the per-frame kernel = the batch path
    return {
        "benchmark": "loads_throughput", "frames": frames, "joints": len(model.names) // 3, "moments": len(model.names),
        "batch_cpu_s": batch_s, "batch_frames_per_s": frames / batch_s,
        "kernel_cpu_s": kernel_s, "kernel_frames_per_s": frames / kernel_s,
        "naive_frames": m, "naive_frames_per_s": m / naive_s, "live_step_frames_per_s": m / live_s,
        "live_step_us": 1e6 * live_s / m, "speedup_batch_vs_naive": (frames / batch_s) / (m / naive_s),
        "max_abs_diff_naive_vs_batch_Nm": agree, "machine": machine(),
    }


def doc_section(r: dict) -> str:
    mc = r["machine"]
    return f"""## Joint loads

`benchmarks/loads_throughput.py` (`python benchmarks/loads_throughput.py --update-doc docs/performance.md`):
both arms with shoulder girdles (4 joints × 3 axes per arm = {r['moments']} moments), synthetic 100 Hz take of
{r['frames']:,} frames ({r['frames'] / 100 / 3600:.2f} h), bimanual handle load, CPU time on one process.

| path | frames/s (CPU) |
|---|---|
| `compute_loads` batch (derivatives + kernel) | {r['batch_frames_per_s']:,.0f} |
| `solve` kernel alone, 4096-frame chunks | {r['kernel_frames_per_s']:,.0f} |
| naive loop: `solve` once per frame | {r['naive_frames_per_s']:,.0f} |
| `LoadsStream.update` per frame (the live stage: batch filter + kernel) | {r['live_step_frames_per_s']:,.0f} ({r['live_step_us']:.0f} µs/frame) |

Batch vs naive per-frame loop: **{r['speedup_batch_vs_naive']:.0f}×**. The per-frame loop and the batch
path give the same moments (max difference {r['max_abs_diff_naive_vs_batch_Nm']:.1e} N·m: one kernel).
A live stream at 100 Hz uses {r['live_step_us'] / 100:.1f} % of its 10 ms frame budget on the loads step.
Measured on {mc['cpu']} ({mc['nproc']} logical CPUs, load {mc.get('loadavg')}), numpy {mc['numpy']},
ergocap commit {mc['ergocap'].get('commit')}.
"""


def update_doc(path: Path, section: str) -> None:
    text = path.read_text() if path.exists() else "# Performance\n"
    pat = re.compile(r"^## Joint loads\n.*?(?=^## |\Z)", re.S | re.M)
    text = pat.sub(section + "\n", text) if pat.search(text) else text.rstrip("\n") + "\n\n" + section
    path.write_text(text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=360000)
    ap.add_argument("--naive-frames", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--update-doc", type=Path)
    a = ap.parse_args(argv)
    r = run(a.frames, a.naive_frames, a.repeat)
    emit(r)
    if a.update_doc:
        update_doc(a.update_doc if a.update_doc.is_absolute() else REPO / a.update_doc, doc_section(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
