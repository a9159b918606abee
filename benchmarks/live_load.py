"""Load and latency of the live service: N simulated 17-IMU suits at 100 Hz over loopback UDP.

A sender process (on its own core) streams N suits as Xsens MVN MXTP02 datagrams (one
avatar per suit, the simulated suit's motion) to 127.0.0.1; the service process, pinned
to ONE core, receives them with :class:`~ergocap.live.sources.mvn.MvnUdpSource` (read on
the event loop) and runs the live service's packet loop
(:class:`~ergocap.service.LiveService`: validation, ordering, kinematics of every
worker of a tick in one ``solve`` call, posture exposure, RULA and REBA (both sides in
one call each), running OCRA posture exposure, warning rules). Latency is the service's
own ``ergocap_frame_latency_seconds``: from the datagram's arrival — the kernel's receive
time stamp, so time spent waiting in the socket buffer counts — to the scores computed.

    python benchmarks/live_load.py [--suits 1 10 20 50] [--seconds 10] [--repeat 3] [--peer /path/to/main] [--doc docs/performance.md]

A dashboard client is connected (the broadcast loop builds and encodes its display
frames on the service's loop, as with a browser open) unless ``--no-dashboard``; every
suit is an allowed avatar (``max_avatars``), and frames the source's worker gate or
backlog drop count as dropped. ``--peer DIR`` runs every level with that checkout's
``src/`` too, interleaved with ours.

Each level runs ``--repeat`` times (a fresh process each); it prints every run and the
median over runs of p50, p99 and max, with the load average around each run (the
machine may be shared). ``--doc`` replaces the ``### Load and latency`` part of the
``## Live service`` section.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import os
import platform
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RATE_HZ = 100.0


def _sender(port: int, n: int, seconds: float, start_at: float, core: int | None) -> None:
    """Stream n suits at 100 Hz on absolute deadlines (a late tick is sent at once)."""
    if core is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {core})
    from ergocap.live.sources.mvn import MvnSender
    from ergocap.live.sources.sim import SimSource

    sim = SimSource(n_workers=n, rate_hz=RATE_HZ)
    tx = MvnSender(port)
    # Pre-encode nothing: the sender does the work a real MVN host would, per sample.
    while time.time() < start_at:
        time.sleep(0.001)
    t0 = time.perf_counter()
    k = 0
    total = int(seconds * RATE_HZ)
    while k < total:
        delay = t0 + k / RATE_HZ - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        for w in range(n):
            tx.send(sim.make_packet(w, k, 0.0), avatar=w)
        k += 1


def _suit_file(tmp: Path) -> Path:
    from ergocap.body.model import FULL_SUIT

    p = tmp / "sim_suit.toml"
    p.write_text('name = "sim17"\necs = "ENU"\n[vcs]\nsegment = "pelvis"\n[segments]\n'
                 + "".join(f'{s} = "{s}"\n' for s in FULL_SUIT))
    return p


class _Dashboard:
    """A connected dashboard as the broadcast loop sees one: it takes every message."""

    def __init__(self) -> None:
        self.messages = 0
        self.bytes = 0

    async def send_text(self, text: str) -> None:
        self.messages += 1
        self.bytes += len(text)


async def _serve(n: int, seconds: float, port: int, suit: Path, dashboard: bool = True) -> dict:
    from ergocap.service import LiveService, ServiceSettings
    from ergocap.live.sources.mvn import MvnUdpSource

    # Every suit an avatar: the source's default bound (32 avatars) would drop the rest.
    src = MvnUdpSource(port, max_avatars=max(32, n))
    svc = LiveService(ServiceSettings(suit=suit, source=f"mvn-udp:{port}", token="bench-token-0123456789"), source=src)
    svc.pipeline.config.rate_hz = RATE_HZ
    dash = _Dashboard()
    if dashboard:  # the display frames (20 Hz) are built and encoded on the same loop
        svc.clients.add(dash)
    await svc.start()
    expected = n * int(seconds * RATE_HZ)
    t_end = time.monotonic() + seconds + 8.0
    while svc.pipeline.stats.frames < expected and time.monotonic() < t_end:
        await asyncio.sleep(0.05)
    await asyncio.sleep(0.2)
    st, ss = svc.pipeline.stats, src.stats
    lat = np.array(svc.latency.recent)
    out = {
        "suits": n, "seconds": seconds, "frames_expected": expected, "frames": st.frames,
        "frames_lost": st.frames_lost,
        "dropped": st.frames_dropped + ss.dropped_oversize + ss.dropped_malformed
        + sum(v for k, v in ss.extra.items() if k.startswith("dropped")),  # the worker gate's and the backlog's
        "datagrams_received": ss.received, "dashboard_messages": dash.messages,
        "p50_ms": float(np.percentile(lat, 50) * 1e3) if lat.size else float("nan"),
        "p99_ms": float(np.percentile(lat, 99) * 1e3) if lat.size else float("nan"),
        "max_ms": float(lat.max() * 1e3) if lat.size else float("nan"),
    }
    await svc.stop()
    return out


def run_one(n: int, seconds: float, server_core: int | None, sender_core: int | None, dashboard: bool = True) -> dict:
    """One load level: a sender process and the service in this (pinned) process."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    if server_core is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {server_core})
    with tempfile.TemporaryDirectory() as tmp:
        suit = _suit_file(Path(tmp))
        ctx = mp.get_context("spawn")
        # The service is up, its socket bound and its kernel loaded (LiveService.start: numba,
        # 1-3 s on a loaded machine) before the first datagram; 2.5 s lost the first ones there.
        start_at = time.time() + 8.0
        proc = ctx.Process(target=_sender, args=(port, n, seconds, start_at, sender_core), daemon=True)
        proc.start()
        try:
            res = asyncio.run(_serve(n, seconds, port, suit, dashboard))
        finally:
            proc.join(seconds + 15)
            if proc.is_alive():
                proc.kill()
    res["cpu_cores_service"] = 1 if server_core is not None else os.cpu_count()
    return res


def _doc_section(results: list[dict], args) -> str:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).resolve().parents[1]).stdout.strip()
    rows = "\n".join(
        f"| {r['suits']} | {r['frames_expected']} | {r['frames']} | {r['frames_lost']} | {r['dropped']} | "
        f"{r['p50_ms']:.3f} | {r['p99_ms']:.3f} | {r['max_ms']:.2f} | "
        f"{', '.join('%.2f' % x['p99_ms'] for x in r.get('runs', [r]))} | "
        f"{r.get('loadavg', [float('nan')] * 2)[0]:.2f}-{r.get('loadavg', [float('nan')] * 2)[1]:.2f} |" for r in results)
    floor = next((r for r in results if r["suits"] == 20), None)
    goal = next((r for r in results if r["suits"] == 50), None)

    def verdict(r, p99):
        if r is None:
            return "not measured"
        ok = r["p99_ms"] <= p99 and r["frames"] == r["frames_expected"] and r["dropped"] == 0
        return ("met" if ok else "NOT met") + f" (p99 {r['p99_ms']:.2f} ms, {r['frames_expected'] - r['frames']} frames short)"

    return f"""
### Load and latency (`benchmarks/live_load.py`)

N simulated 17-IMU suits at 100 Hz, sent by a separate process as Xsens MVN MXTP02 UDP
datagrams over 127.0.0.1 and received by the service process **pinned to one core**
(`MvnUdpSource` read on the event loop → `LiveService`: validation, counter ordering, the
frames of every worker of a tick through one `solve` call, posture exposure, RULA and REBA
with both sides in one call each, running OCRA posture exposure, warning rules).
Latency = the service's `ergocap_frame_latency_seconds`, from the datagram's arrival (the
kernel's receive time stamp, `SO_TIMESTAMPNS`: waiting in the socket buffer counts) to
the scores. {args.seconds:g} s per run, {args.repeat} runs per level (a fresh process each),
medians over the runs; machine: {platform.machine()}, {os.cpu_count()} CPUs, Python
{platform.python_version()}, commit `{commit}`; load average (1 min) around the runs in the
last column: the machine was shared with other work.

| suits | frames sent | frames processed (min) | lost (max) | dropped (max) | p50 ms | p99 ms | max ms | p99 per run | load avg |
|---|---|---|---|---|---|---|---|---|---|
{rows}

Floor (20 suits, one core, p99 ≤ 5 ms, no drop): {verdict(floor, 5.0)}.
Goal (50 suits, p99 ≤ 2 ms): {verdict(goal, 2.0)}.
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suits", type=int, nargs="+", default=[1, 10, 20, 50])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--doc", type=Path, default=None, help="Append the figures to this markdown file.")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--repeat", type=int, default=3, help="Runs per level (medians are reported).")
    ap.add_argument("--no-dashboard", action="store_true", help="No dashboard client (no display frames built).")
    ap.add_argument("--peer", type=Path, default=None,
                    help="Another checkout: each run is repeated with its src/ (interleaved), reported as 'peer'.")
    args = ap.parse_args()
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    server_core = cores[0] if cores else None
    sender_core = cores[1] if len(cores) > 1 else None
    sides = {"ours": Path(__file__).resolve().parents[1] / "src"}
    if args.peer is not None:
        sides["peer"] = args.peer.resolve() / "src"
    per_side: dict[str, list[dict]] = {s: [] for s in sides}
    for n in args.suits:
        runs: dict[str, list[dict]] = {s: [] for s in sides}
        for k in range(max(1, args.repeat)):
            for side, src in sides.items():  # interleaved: the machine's load moves both alike
                load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
                # Each run in a fresh process: one run's sockets and state never load the next.
                r = subprocess.run([sys.executable, __file__, "--_one", str(n), str(args.seconds), str(server_core),
                                    str(sender_core), "0" if args.no_dashboard else "1"], capture_output=True, text=True,
                                   env=dict(os.environ, PYTHONPATH=str(src)))
                if r.returncode != 0:
                    print(r.stderr, file=sys.stderr)
                    raise SystemExit(f"{side}: level {n} failed")
                res = json.loads(r.stdout.strip().splitlines()[-1])
                res["loadavg_1min"] = [load, os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")]
                runs[side].append(res)
                print(f"{side:4s} {n:3d} suits, run {k + 1}: p50 {res['p50_ms']:.3f} ms  p99 {res['p99_ms']:.3f} ms  "
                      f"max {res['max_ms']:.2f} ms  frames {res['frames']}/{res['frames_expected']}  "
                      f"lost {res['frames_lost']}  dropped {res['dropped']}  "
                      f"load {res['loadavg_1min'][0]:.2f}->{res['loadavg_1min'][1]:.2f}", flush=True)
        for side, rs in runs.items():
            med = {k: float(np.median([r[k] for r in rs])) for k in ("p50_ms", "p99_ms", "max_ms")}
            agg = dict(rs[0], **med)
            agg.update(frames=min(r["frames"] for r in rs), frames_lost=max(r["frames_lost"] for r in rs),
                       dropped=max(r["dropped"] for r in rs), runs=rs, side=side,
                       loadavg=[min(min(r["loadavg_1min"]) for r in rs), max(max(r["loadavg_1min"]) for r in rs)])
            per_side[side].append(agg)
            print(f"{side:4s} {n:3d} suits, median of {len(rs)}: p50 {med['p50_ms']:.3f} ms  p99 {med['p99_ms']:.3f} ms  "
                  f"max {med['max_ms']:.2f} ms", flush=True)
    results = per_side["ours"]
    if args.json:
        args.json.write_text(json.dumps(per_side, indent=1))
    if args.doc:
        text = args.doc.read_text() if args.doc.exists() else ""
        if "## Live service" not in text:
            text = text.rstrip() + "\n\n## Live service\n"
        head, _, tail = text.partition("## Live service")
        # Replace the load-and-latency part of the section; keep whatever follows it.
        body, sep, rest = tail.partition("\n### Load and latency")
        after = ""
        if sep:
            nxt = rest.find("\n### ")
            nxt2 = rest.find("\n## ")
            cut = min([x for x in (nxt, nxt2) if x >= 0], default=-1)
            after = rest[cut:] if cut >= 0 else ""
        args.doc.write_text(head + "## Live service" + body.rstrip() + "\n" + _doc_section(results, args).rstrip()
                            + "\n" + after)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--_one":
        n, secs, sc, tc = int(sys.argv[2]), float(sys.argv[3]), sys.argv[4], sys.argv[5]
        dash = len(sys.argv) <= 6 or sys.argv[6] == "1"
        out = run_one(n, secs, None if sc == "None" else int(sc), None if tc == "None" else int(tc), dash)
        print(json.dumps(out))
    else:
        main()
