#!/usr/bin/env python3
"""A fleet of synthetic 8-hour shifts on Ray against a plain multiprocessing pool, on the same cores.

    unshare -n bash -c 'ip link set lo up && .venv/bin/python benchmarks/fleet_assess.py [--shifts 20] [--hours 8] [--cpus 2]'

(Ray binds the machine's network addresses: run it in a loopback-only namespace, as
the tests do.) Each shift is one task (``shift_task``): a synthetic 17-IMU suit at 100 Hz
(``_synthetic.SyntheticSuit``, seed = the shift's number), its N-pose calibration, then
chunk by chunk (60 s) ``compute_kinematics``, the OCRA posture exposure of both arms
(``PostureExposure.update``, chunk-invariant: the PoM of the whole shift) and the RULA
and REBA scores of every frame (their distributions kept) — the stages ``assess`` runs,
in bounded memory (an 8-h take held whole, as ``assess`` holds a take, is ~10 GB).
Generating the data is timed apart inside the task and reported.

Both engines run the same function on the same shifts with the same number of
processes: ``ergocap.fleet.RayEngine.map`` (one Ray task per shift on a local cluster of
``--cpus`` CPUs; its start-up is timed apart) and ``multiprocessing.Pool(--cpus).map``
(chunksize 1). Reported per engine: makespan, shifts per hour, and the median of the
per-shift wall and CPU times; per shift, the check that both engines gave the same
numbers (PoM, RULA/REBA histograms). Prints ONE JSON line.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import emit, machine  # noqa: E402

HERE = str(Path(__file__).resolve().parent)


def shift_task(job: tuple[int, float, float]) -> dict:
    """Assess one synthetic shift chunk by chunk (see the module docstring)."""
    seed, hours, chunk_s = job
    if HERE not in sys.path:  # a Ray worker process: the benchmarks' helpers are next to this script
        sys.path.insert(0, HERE)
    from _synthetic import SyntheticSuit

    from ergocap.body.model import FULL_SUIT, build_body_model
    from ergocap.calibration import calibrate
    from ergocap.ergonomics.ocra import PostureConfig, PostureExposure
    from ergocap.ergonomics.reba import RebaConfig, reba_scores
    from ergocap.ergonomics.rula import RulaConfig, rula_scores
    from ergocap.kinematics import _compiled, compute_kinematics

    w0, c0 = time.perf_counter(), time.process_time()
    _compiled.preload()  # as the fleet worker does: the compiled kernel for every 60-s chunk (counted)
    gen = 0.0
    sim = SyntheticSuit(segments=FULL_SUIT, rate_hz=100.0, seed=seed)
    suit, body = sim.suit(), build_body_model(FULL_SUIT)
    g0 = time.process_time()
    static = sim.recording(0.0, 400)
    gen += time.process_time() - g0
    cal = calibrate(suit, {"npose": static}, body=body)
    posture: dict[str, PostureExposure] = {}
    hist = {"rula": np.zeros(8, np.int64), "reba": np.zeros(16, np.int64)}
    frames = 0
    it = sim.chunks(hours * 3600.0, chunk_s)
    while True:
        g0 = time.process_time()
        rec = next(it, None)
        gen += time.process_time() - g0
        if rec is None:
            break
        kin = compute_kinematics(rec, suit, cal, body)
        names = tuple(kin.angle_names)
        if not posture:
            posture = {limb: PostureExposure(PostureConfig(limb, names)) for limb in ("right", "left")}
        for pe in posture.values():
            pe.update(kin.angles_rad)
        for side in ("right", "left"):
            hist["rula"] += np.bincount(rula_scores(kin.angles_rad, names, RulaConfig(side=side)).score, minlength=8)[:8]
            hist["reba"] += np.bincount(reba_scores(kin.angles_rad, names, RebaConfig(side=side)).score, minlength=16)[:16]
        frames += rec.n_samples
    pom = {limb: pe.result().multiplier for limb, pe in posture.items()}
    import resource

    return {"seed": seed, "frames": frames, "wall_s": time.perf_counter() - w0, "cpu_s": time.process_time() - c0,
            "generation_cpu_s": gen, "pid": os.getpid(), "pom": pom,
            "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,  # the process's peak so far
            "rula_hist": hist["rula"].tolist(), "reba_hist": hist["reba"].tolist()}


def _summary(results: list[dict], makespan_s: float) -> dict:
    return {"makespan_s": makespan_s, "shifts_per_hour": 3600.0 * len(results) / makespan_s,
            "median_shift_wall_s": statistics.median(r["wall_s"] for r in results),
            "median_shift_cpu_s": statistics.median(r["cpu_s"] for r in results),
            "median_generation_cpu_s": statistics.median(r["generation_cpu_s"] for r in results),
            "processes": len({r["pid"] for r in results}),
            "max_rss_mb": max(r["max_rss_mb"] for r in results),
            "frames_per_wall_s": sum(r["frames"] for r in results) / makespan_s}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shifts", type=int, default=20)
    ap.add_argument("--hours", type=float, default=8.0)
    ap.add_argument("--chunk-s", type=float, default=60.0)
    ap.add_argument("--cpus", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--engines", default="pool,ray", help="comma-separated: pool, ray (in that order)")
    a = ap.parse_args(argv)
    jobs = [(k, a.hours, a.chunk_s) for k in range(a.shifts)]
    out: dict = {"benchmark": "fleet_assess", "shifts": a.shifts, "hours": a.hours, "imus": 17, "rate_hz": 100.0,
                 "frames_per_shift": int(round(a.hours * 3600 * 100)), "cpus": a.cpus, "machine": machine()}
    results: dict[str, list[dict]] = {}
    for engine in a.engines.split(","):
        if engine == "pool":
            t0 = time.perf_counter()
            with mp.get_context("forkserver").Pool(a.cpus) as pool:
                start = time.perf_counter() - t0
                t1 = time.perf_counter()
                res = pool.map(shift_task, jobs, chunksize=1)
                span = time.perf_counter() - t1
        elif engine == "ray":
            from ergocap.fleet import RayEngine, ray_session

            t0 = time.perf_counter()
            with ray_session(num_cpus=a.cpus) as ray:
                eng = RayEngine(ray)
                start = time.perf_counter() - t0
                t1 = time.perf_counter()
                res = eng.map(shift_task, jobs)
                span = time.perf_counter() - t1
                out["ray_version"] = ray.__version__
        else:
            raise SystemExit(f"unknown engine {engine!r}")
        results[engine] = res
        out[engine] = dict(_summary(res, span), startup_s=start)
        print(f"fleet_assess: {engine}: {span:.1f} s for {a.shifts} shifts (start-up {start:.1f} s)", file=sys.stderr)
    if "pool" in results and "ray" in results:
        same = all(p["pom"] == r["pom"] and p["rula_hist"] == r["rula_hist"] and p["reba_hist"] == r["reba_hist"]
                   for p, r in zip(results["pool"], results["ray"]))
        out["same_numbers"] = same
        out["ray_over_pool_makespan"] = out["ray"]["makespan_s"] / out["pool"]["makespan_s"]
    out["check"] = {"frames": [r["frames"] for r in next(iter(results.values()))][:3],
                    "pom_shift0": next(iter(results.values()))[0]["pom"]}
    out["machine"]["loadavg_end"] = machine()["loadavg"]
    emit(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
