"""Valid data under a garbage flood: N real suits at 100 Hz over loopback UDP, plus a flood of bad datagrams.

The load of ``live_load.py`` (N simulated 17-IMU suits as Xsens MVN MXTP02 datagrams from
a sender process; the service pinned to one core) with a second sender process
flooding the same port at ``--rate`` datagrams per second: ``random`` (bytes that are
not MVN), ``wellformed`` (valid MXTP02 samples of avatars that do not stream, random
counters: what made fake workers) or ``mix`` (half each). Figures: the share of the
real suits' frames processed, frames lost, workers made, p50/p99 latency, the kernel's
drops of the socket. Run it against another checkout to compare (the code measured is
whatever ``import ergocap`` finds):

    python benchmarks/live_flood.py [--suits 20] [--seconds 5] [--rates 0 4000 80000] [--kind mix]
    PYTHONPATH=/path/to/other/src python benchmarks/live_flood.py ...

Prints ONE JSON line (one entry per rate).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import os
import random
import socket
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import live_load  # noqa: E402  (the real suits' sender and the suit file)
from _common import code_state  # noqa: E402


def _garbage_pool(kind: str, n: int = 4000, seed: int = 5) -> list[bytes]:
    from ergocap.live.sources.mvn import encode_pose

    rng = random.Random(seed)
    out = []
    for i in range(n):
        k = kind if kind != "mix" else ("random" if i % 2 else "wellformed")
        if k == "random":
            out.append(bytes(rng.randrange(256) for _ in range(rng.choice((20, 100, 568)))))
        else:  # a whole 17-segment sample of an avatar that does not stream, with any counter
            q = np.tile([1.0, 0, 0, 0], (17, 1))
            out.append(encode_pose(rng.randrange(2**32), rng.randrange(2**32), rng.randrange(60, 256), range(1, 18), q)[0])
    return out


def _wait_start(ready, start) -> float:
    """Tell the parent this process is ready; wait for the common start time it then sets."""
    with ready.get_lock():
        ready.value += 1
    while start.value == 0:
        time.sleep(0.005)
    return start.value


def _suits(port: int, n: int, seconds: float, core: int | None, ready, start, done) -> None:
    import ergocap.live.sources.mvn  # noqa: F401  (imported before the clock starts)
    import ergocap.live.sources.sim  # noqa: F401

    t = _wait_start(ready, start)
    live_load._sender(port, n, seconds, t, core)
    done.value = 1


def _flood(port: int, rate: float, seconds: float, kind: str, core: int | None, sent, ready, start) -> None:
    if core is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {core})
    pool = _garbage_pool(kind)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    addr = ("127.0.0.1", port)
    start_at = _wait_start(ready, start)
    while time.time() < start_at:
        time.sleep(0.001)
    t0 = time.perf_counter()
    i = 0
    end = t0 + seconds
    while True:
        now = time.perf_counter()
        if now >= end:
            break
        due = int((now - t0) * rate)
        while i < due:
            try:
                s.sendto(pool[i % len(pool)], addr)
            except OSError:
                pass
            i += 1
        time.sleep(0.0005)
    sent.value = i


async def _serve(n: int, seconds: float, src, svc, ready, start, done, n_procs: int) -> dict:
    await svc.start()
    hb = getattr(src, "host_buffer_overflows", None)
    overflows0 = hb() if callable(hb) else None
    expected = n * int(seconds * live_load.RATE_HZ)
    while ready.value < n_procs:  # the senders have imported what they need
        await asyncio.sleep(0.05)
    start.value = time.time() + 0.5
    while not done.value:
        await asyncio.sleep(0.05)
    t_end = time.monotonic() + 5.0  # what is still queued
    while time.monotonic() < t_end:
        await asyncio.sleep(0.05)
        real = sum(w.frames for name, w in svc.pipeline.workers.items() if name in {f"mvn{i}" for i in range(n)})
        if real >= expected:
            break
    await asyncio.sleep(0.3)
    names = {f"mvn{i}" for i in range(n)}
    kd = getattr(src, "kernel_drops", None)
    kernel = kd() if callable(kd) else None  # read while the socket is open
    # Receive-buffer overflows of the host during the run (RcvbufErrors; kernel_drops also
    # counts what the socket filter refused).
    overflows = hb() - overflows0 if callable(hb) and overflows0 is not None else None
    # The record as the service leaves it: stop() drains and finishes the stages (each
    # worker's newest frame waits in the engine for the next tick until then).
    await svc.stop()
    real_w = [w for k, w in svc.pipeline.workers.items() if k in names]
    lat = np.array(svc.latency.recent)
    out = {"suits": n, "frames_expected": expected, "frames": sum(w.frames for w in real_w),
           "frames_lost": sum(w.frames_lost for w in real_w), "workers": len(svc.pipeline.workers),
           "fake_workers": len(svc.pipeline.workers) - len(real_w),
           "p50_ms": float(np.percentile(lat, 50) * 1e3) if lat.size else None,
           "p99_ms": float(np.percentile(lat, 99) * 1e3) if lat.size else None,
           "kernel_drops": kernel, "host_rcvbuf_errors": overflows,
           "receive_buffer_bytes": getattr(src, "rcvbuf_bytes", None),
           "source": {"received": src.stats.received, "malformed": src.stats.dropped_malformed, **src.stats.extra}}
    return out


def run_one(n: int, seconds: float, rate: float, kind: str, server_core, sender_core) -> dict:
    from ergocap.live.sources.mvn import MvnUdpSource
    from ergocap.service import LiveService, ServiceSettings

    if server_core is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {server_core})
    with tempfile.TemporaryDirectory() as tmp:
        suit = live_load._suit_file(Path(tmp))
        # The service and its socket are ready before the senders start (a loaded machine
        # can take seconds to build the pipeline).
        src = MvnUdpSource(0)
        port = src.port
        svc = LiveService(ServiceSettings(suit=suit, source=f"mvn-udp:{port}", token="bench-token-0123456789"),
                          source=src)
        svc.pipeline.config.rate_hz = live_load.RATE_HZ
        ctx = mp.get_context("spawn")
        sent, ready, start, done = ctx.Value("l", 0), ctx.Value("l", 0), ctx.Value("d", 0.0), ctx.Value("l", 0)
        procs = [ctx.Process(target=_suits, args=(port, n, seconds, sender_core, ready, start, done), daemon=True)]
        if rate > 0:
            procs.append(ctx.Process(target=_flood, args=(port, rate, seconds, kind, sender_core, sent, ready, start),
                                     daemon=True))
        for p in procs:
            p.start()
        try:
            res = asyncio.run(_serve(n, seconds, src, svc, ready, start, done, len(procs)))
        finally:
            for p in procs:
                p.join(seconds + 15)
                if p.is_alive():
                    p.kill()
    res.update(rate_requested=rate, garbage_sent=int(sent.value), garbage_rate=round(sent.value / seconds), kind=kind,
               valid_share=res["frames"] / res["frames_expected"])
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suits", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--rates", type=float, nargs="+", default=[0.0, 4000.0, 80000.0])
    ap.add_argument("--kind", choices=("random", "wellformed", "mix"), default="mix")
    args = ap.parse_args()
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    sc = cores[0] if cores else None
    tc = cores[1] if len(cores) > 1 else None
    import subprocess

    out = []
    for rate in args.rates:
        r = subprocess.run([sys.executable, __file__, "--_one", str(args.suits), str(args.seconds), str(rate), args.kind,
                            str(sc), str(tc)], capture_output=True, text=True)
        if r.returncode != 0:
            print(r.stderr, file=sys.stderr)
            raise SystemExit(f"rate {rate} failed")
        res = json.loads(r.stdout.strip().splitlines()[-1])
        res["loadavg_1min"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
        print(f"# rate {rate:g}/s ({res['garbage_rate']}/s sent): valid {100 * res['valid_share']:.1f} %, lost "
              f"{res['frames_lost']}, fake workers {res['fake_workers']}, p99 {res['p99_ms']} ms, kernel drops "
              f"{res['kernel_drops']}, buffer overflows (host) {res.get('host_rcvbuf_errors')}", file=sys.stderr, flush=True)
        out.append(res)
    print(json.dumps({"benchmark": "live_flood", "code": code_state(), "suits": args.suits, "seconds": args.seconds,
                      "kind": args.kind, "runs": out}))


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--_one":
        n, secs, rate, kind, sc, tc = (int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), sys.argv[5],
                                       sys.argv[6], sys.argv[7])
        print(json.dumps(run_one(n, secs, rate, kind, None if sc == "None" else int(sc),
                                 None if tc == "None" else int(tc))))
    else:
        main()
