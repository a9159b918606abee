"""Batch kinematics throughput, 17 IMUs (issue 15: ≥ 1 M frames per CPU second).

    python benchmarks/kinematics_throughput.py [--frames 200000] [--repeat 7] [--peer-kernel OTHER/src/ergocap/kinematics/_compiled.py]

``kinematics.solve`` on a synthetic 17-IMU take (``_synthetic.SyntheticSuit``: smooth joint
motion, random mountings, sensor noise), CPU time (``time.process_time``), median of
``--repeat`` passes after one warm-up, one process:

- ours: the compiled kernel (``solve(..., compiled=True)``, one call over the take: what
  ``compute_kinematics`` runs for takes of ≥ ``COMPILED_MIN_QUATERNIONS``);
- peer: the array form (``compiled=False``) in 2048-frame chunks — the code of main
  before the compiled kernel, unchanged, which ``compute_kinematics`` still runs on short
  takes.

- ``--peer-kernel FILE``: also another version of the compiled kernel (e.g. main's
  ``_compiled.py`` from a ``git worktree``), loaded from that file, compiled in this
  process and timed in the same interleaved passes on the same arrays.

Also the largest difference between the two (≤ 1e-12 is the contract) and the one-off
costs of the compiled kernel: numba's import and loading the kernel from its disk cache.
Prints one JSON line.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit, machine  # noqa: E402
from _synthetic import SyntheticSuit  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--peer-kernel", type=Path, default=None)
    a = ap.parse_args()
    from ergocap.body.model import FULL_SUIT, build_body_model
    from ergocap.calibration import calibrate
    from ergocap.kinematics import motion

    sim = SyntheticSuit(segments=FULL_SUIT, seed=0)
    suit, body = sim.suit(), build_body_model(FULL_SUIT)
    cal = calibrate(suit, {"npose": sim.recording(0.0, 400)}, body=body)
    model = motion.build_model(body, cal)
    q = np.ascontiguousarray(motion._ordered_quats(sim.recording(10.0, a.frames), suit, model.segments))

    c0 = time.process_time()
    import numba  # noqa: F401

    numba_import = time.process_time() - c0
    c0 = time.process_time()
    motion.solve(model, q[:1], compiled=True)
    kernel_load = time.process_time() - c0

    def array_form():
        for i in range(0, len(q), 2048):
            motion.solve(model, q[i:i + 2048], compiled=False)

    def compiled():
        motion.solve(model, q, compiled=True)

    cases = [("ours_compiled", compiled), ("peer_array_form", array_form)]
    if a.peer_kernel is not None:
        cases.append(("peer_kernel", _other_kernel(a.peer_kernel, model, q)))
    times = {name: [] for name, _ in cases}
    for _, fn in cases:
        fn()
    for _ in range(a.repeat):  # interleaved: a burst of load on the shared machine hits both
        for name, fn in cases:
            c0 = time.process_time()
            fn()
            times[name].append(time.process_time() - c0)
    ref = motion.solve(model, q[:20000], compiled=False)
    got = motion.solve(model, q[:20000], compiled=True)
    diff = max(float(np.nanmax(np.abs(r - g))) for r, g in zip(ref, got))
    rate = {k: a.frames / statistics.median(v) for k, v in times.items()}
    emit({"benchmark": "kinematics_throughput", "peer_kernel": str(a.peer_kernel) if a.peer_kernel else None, "imus": len(model.segments), "angles": len(model.angle_names),
          "points": len(model.point_names), "frames": a.frames, "repeat": a.repeat,
          "frames_per_cpu_s": {k: round(v) for k, v in rate.items()},
          "frames_per_cpu_s_all": {k: [round(a.frames / t) for t in v] for k, v in times.items()},
          "ratio": round(rate["ours_compiled"] / rate["peer_array_form"], 2),
          "max_abs_difference": diff, "numba_import_cpu_s": round(numba_import, 3),
          "kernel_load_cpu_s": round(kernel_load, 3), "machine": machine()})


def _other_kernel(path: Path, model, q):
    """Another ``_compiled.py``'s kernel on the same model and frames (its plumbing is this one's)."""
    import importlib.util

    from numba import njit

    spec = importlib.util.spec_from_file_location("peer_compiled", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    jit = njit(nogil=True, error_model="numpy")
    for name in ("_atan2", "_wrap", "_qmul", "_rotate"):
        setattr(mod, name, jit(getattr(mod, name)))
    kern = jit(mod._solve)
    axes, ptr, idx = model._compiled
    n = len(q)

    def run():  # fresh outputs per call, as solve() allocates them (their first touch is part of the cost)
        out = (np.empty(q.shape), np.empty((n, len(model.angle_names))), np.empty((n, len(model.point_names), 3)))
        kern(q, model.q_VCS_ECS, model.q_TRF_BCS, model._jp, model._jc, model._jB, axes, model._dof_j, model._dof_i,
             model._dof_sign, model._seg_parent, model._offsets, ptr, idx, model._point_seg, model._point_off, *out)

    return run


if __name__ == "__main__":
    main()
