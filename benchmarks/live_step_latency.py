#!/usr/bin/env python3
"""The live service's tick, as ``ergocap serve`` runs it: datagrams or replayed packets in,
scores, warnings and the dashboard's message out — ours against a peer checkout, same run.

    python benchmarks/live_step_latency.py [--suits 1 50] [--ticks 1500] [--repeat 3] [--peer /path/to/main]

What one tick is (the call chain of :class:`ergocap.service.LiveService` with its default
stages — RULA, REBA, running OCRA — and default warning rules, no HTTP or socket):

- ``mvn`` (``serve --source mvn-udp:PORT``): the tick's MXTP02 datagrams of N simulated
  17-segment suits (``SimSource`` motion, encoded as an MVN host sends them) →
  ``MvnUdpSource``'s decoder and worker gate → ``LivePipeline.ingest_many`` → the
  service's ``_flush_when_ready`` → ``LiveService.flush`` (kinematics of every suit of the
  tick, exposure, RULA/REBA, OCRA buffering, warning rules, latency histogram) → the
  background OCRA update the service runs after the tick;
- ``replay`` (``serve --source replay:...``): the bundled upper-limb drinking trial (4
  IMUs, 120 Hz, the example suit's heading stage: magnetometer + joint constraints; the
  drinking task), one packet per tick, through the packet path (``LivePipeline.ingest`` → ``LiveService.flush``).

``scores`` = from the tick's first byte to the end of ``LiveService.flush`` (what the
service's latency histogram stamps, minus the time in the socket); ``tick`` = all the
event loop does for the tick, the background OCRA update included; ``loop`` = ``tick``
plus the dashboard's message at ``display_hz`` as the broadcast loop builds it with a
dashboard open — ours one share of the workers per tick (``display_slices``), the peer
the whole ``display_frame`` + ``json.dumps`` every ``100 / display_hz`` ticks — the loop
is busy for that long before the next datagrams are read. Each is timed in CPU (``thread_time``) and
wall time (``perf_counter``); the CPU figures are the ones to compare on a shared machine.
Each (side, mode, suits) runs ``--repeat`` times in a fresh process, interleaved ours/peer,
and the medians over the runs of p50 / p99 are printed. ``--peer DIR``: a checkout (or
``git archive`` snapshot) whose ``src/`` is timed the same way (the script only uses
names that exist on both sides). Prints ONE JSON line (``--json FILE`` also writes it).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
EX = ROOT / "examples" / "upperlimb_imu_optical"
RATE_HZ = 100.0


def _suit_file(tmp: Path) -> Path:
    from ergocap.body.model import FULL_SUIT

    p = tmp / "sim_suit.toml"
    p.write_text('name = "sim17"\necs = "ENU"\n[vcs]\nsegment = "pelvis"\n[segments]\n'
                 + "".join(f'{s} = "{s}"\n' for s in FULL_SUIT))
    return p


def _mvn(n: int, n_ticks: int):
    """The service fed by an (unopened) MVN UDP source; the datagrams of every tick."""
    from ergocap.live.sources.mvn import MvnUdpSource, encode_pose, segment_id
    from ergocap.live.sources.sim import SimSource
    from ergocap.service import LiveService, ServiceSettings

    tmp = Path(tempfile.mkdtemp())
    src = MvnUdpSource(0, max_avatars=max(32, n))
    svc = LiveService(ServiceSettings(suit=_suit_file(tmp), source="mvn-udp:0", token="bench-token-0123456789"),
                      source=src)
    svc.pipeline.config.rate_hz = RATE_HZ
    sim = SimSource(n_workers=n, rate_hz=RATE_HZ)
    ids = None
    ticks = []
    for k in range(n_ticks):
        dg = []
        for w in range(n):
            pk = sim.make_packet(w, k, 0.0)
            ids = ids or [segment_id(s) for s in pk.sensors]
            dg += encode_pose(k, int(round(k * 1000 / RATE_HZ)), w, ids, pk.quat)
        ticks.append(dg)
    asm, gate, pl = src.assembler, src.gate, svc.pipeline

    def tick(dg: list[bytes]) -> None:
        now = time.monotonic()
        for pkts, quat, _ in asm.feed_bursts(dg, [now] * len(dg)):
            through = gate.passes(pkts)
            if through is None:
                pl.ingest_many(pkts, quat)
            elif through:
                pl.ingest_many(through, None)
        svc._flush_when_ready(None, max(0.0, float(svc.settings.gather_ms)) / 1000.0)

    return svc, ticks, tick


def _replay(n_ticks: int):
    """The service on the bundled drinking trial, calibrated as the README does: the example
    suit's own heading stage (magnetometer + the elbow's and wrist's joint constraints, the
    session prior from trials 01-05, 09, 10), what ``ergocap serve`` runs with that calibration."""
    from dataclasses import replace

    from ergocap.live.sources.replay import ReplaySource
    from ergocap.pipeline import Pipeline
    from ergocap.service import LiveService, ServiceSettings

    t = EX / "trials"
    p = Pipeline.from_files(EX / "suit.toml", task=EX / "drinking_task.toml")
    p.calibrate({"npose": (t / "01_N_cali", (0.0, 1.0))},
                {"elbow_flexion": t / "02_eFlexCali", "elbow_pronation": t / "03_eProCali",
                 "wrist_flexion": t / "04_wFlexCali", "wrist_deviation": t / "05_wDevCali"},
                heading_trials=[t / "09_sEleCali", t / "10_sProCali"])
    trial = t / "18_drinking"
    src = ReplaySource(trial, speed=0, loop=True, format=p.suit.format)
    svc = LiveService(ServiceSettings(suit=EX / "suit.toml", source=f"replay:{trial}", token="bench-token-0123456789"),
                      source=src, pipeline=p)
    items = [pk for _, pk in src.items]
    span = len(items)
    pkts = []
    for k in range(n_ticks):
        r, i = divmod(k, span)
        pk = items[i]
        pkts.append(replace(pk, counter=(pk.counter or 0) + r * span,
                            sample_time_s=pk.sample_time_s + r * src.period_s))
    pl = svc.pipeline

    def tick(pk) -> None:
        pl.ingest(replace(pk, arrival_time_s=time.monotonic()))
        svc.flush()

    return svc, pkts, tick


def run_one(mode: str, n: int, n_ticks: int, warmup: int) -> dict:
    """One run in this process: ``warmup`` ticks, then ``n_ticks`` timed ones."""
    import ergocap.service.live_service as ls

    svc, items, tick = _mvn(n, warmup + n_ticks) if mode == "mvn" else _replay(warmup + n_ticks)
    prepare = getattr(svc, "prepare", None)  # what LiveService.start does first (where the side has it)
    compiled = bool(prepare()) if prepare is not None else False
    fl = svc.flush
    marks: dict[str, float] = {}

    def flush_marked(*a, **k):  # the end of LiveService.flush: scores and warnings out
        out = fl(*a, **k)
        marks.setdefault("cpu", time.thread_time())
        marks.setdefault("wall", time.perf_counter())
        return out

    # The service runs the background (OCRA) update with call_soon after the tick: here,
    # with no running loop, LiveService.flush runs it at once, after its latency stamp —
    # the scores are out when it starts.
    bg = svc._run_background

    def background_marked():
        marks["cpu"], marks["wall"] = time.thread_time(), time.perf_counter()
        bg()

    svc.flush = flush_marked
    svc._run_background = background_marked
    every = max(1, int(round(RATE_HZ / svc.settings.display_hz)))
    cpu = time.thread_time
    wall = time.perf_counter
    res = {k: np.zeros(n_ticks) for k in ("scores_cpu", "scores_wall", "tick_cpu", "tick_wall", "loop_cpu", "loop_wall")}
    disp_cpu = []
    sliced = hasattr(svc, "display_slices")
    building = None
    for k in range(warmup + n_ticks):
        c0, w0 = cpu(), wall()
        marks.clear()
        tick(items[k])
        c1, w1 = cpu(), wall()
        if sliced:  # ours: the broadcast loop builds the message a share of the workers per wake-up
            if building is None and k % every == 0:
                building = svc.display_slices(every)
            if building is not None and next(building, None) is not None:
                building = None
        elif k % every == 0:  # the peer: the whole message at once
            json.dumps(svc.display_frame())
        c2, w2 = cpu(), wall()
        if k >= warmup:
            j = k - warmup
            res["scores_cpu"][j] = marks.get("cpu", c1) - c0
            res["scores_wall"][j] = marks.get("wall", w1) - w0
            res["tick_cpu"][j], res["tick_wall"][j] = c1 - c0, w1 - w0
            res["loop_cpu"][j], res["loop_wall"][j] = c2 - c0, w2 - w0
            disp_cpu.append(c2 - c1)
    st = svc.pipeline.stats
    frames_expected = (warmup + n_ticks) * (n if mode == "mvn" else 1)
    src_stats = svc.source.stats
    dropped = (st.frames_dropped + st.frames_lost + src_stats.dropped_oversize + src_stats.dropped_malformed
               + sum(v for k, v in src_stats.extra.items() if k.startswith("dropped")))
    out = {"mode": mode, "suits": n, "ticks": n_ticks, "frames": st.frames, "frames_expected": frames_expected,
           "dropped": int(dropped), "alerts": sum(svc.alerts.counts.values()), "compiled_kernel": compiled,
           "display_cpu_ms_per_message": float(np.sum(disp_cpu) * 1e3 / max(1, n_ticks // every)),
           "display_sliced": sliced}
    for k, v in res.items():
        ms = v * 1e3
        out[k + "_ms"] = {"p50": float(np.percentile(ms, 50)), "p99": float(np.percentile(ms, 99)),
                          "max": float(ms.max())}
    out["ergocap_path"] = str(Path(ls.__file__).resolve().parents[1])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--suits", type=int, nargs="+", default=[1, 50], help="MVN suits per tick (mode mvn)")
    ap.add_argument("--modes", nargs="+", default=["mvn", "replay"], choices=["mvn", "replay"])
    ap.add_argument("--ticks", type=int, default=1500, help="timed ticks per run")
    ap.add_argument("--warmup", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=3, help="runs per case (a fresh process each; medians)")
    ap.add_argument("--peer", type=Path, default=None, help="another checkout: its src/ is timed as the peer")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    sys.path.insert(0, str(HERE))
    from _common import emit, machine

    sides = {"ours": ROOT / "src"}
    if a.peer is not None:
        sides["peer"] = a.peer.resolve() / "src"
    cases = [("mvn", n) for n in a.suits if "mvn" in a.modes] + ([("replay", 1)] if "replay" in a.modes else [])
    runs: dict[str, dict[str, list[dict]]] = {s: {} for s in sides}
    load = [os.getloadavg()[0]]
    for mode, n in cases:
        for _ in range(max(1, a.repeat)):
            for side, src in sides.items():  # interleaved: a burst of load hits both sides alike
                env = dict(os.environ, PYTHONPATH=str(src))
                r = subprocess.run([sys.executable, __file__, "--_one", mode, str(n), str(a.ticks), str(a.warmup)],
                                   capture_output=True, text=True, env=env)
                if r.returncode != 0:
                    print(r.stderr, file=sys.stderr)
                    raise SystemExit(f"{side} {mode} {n} failed")
                res = json.loads(r.stdout.strip().splitlines()[-1])
                res["loadavg_1min"] = os.getloadavg()[0]
                runs[side].setdefault(f"{mode}:{n}", []).append(res)
                print(f"{side:5s} {mode:6s} {n:3d} suits: scores cpu p50 {res['scores_cpu_ms']['p50']:.3f} "
                      f"p99 {res['scores_cpu_ms']['p99']:.3f} | tick cpu p99 {res['tick_cpu_ms']['p99']:.3f} | "
                      f"loop cpu p99 {res['loop_cpu_ms']['p99']:.3f} wall p99 {res['loop_wall_ms']['p99']:.3f} ms | "
                      f"display {res['display_cpu_ms_per_message']:.2f} ms/message | frames {res['frames']}/{res['frames_expected']} "
                      f"dropped {res['dropped']} | load {res['loadavg_1min']:.2f}", file=sys.stderr, flush=True)
    load.append(os.getloadavg()[0])
    summary: dict[str, dict] = {}
    for side, per in runs.items():
        for case, rs in per.items():
            s = summary.setdefault(case, {})
            s[side] = {f"{k}_{q}": float(np.median([r[k + "_ms"][q] for r in rs]))
                       for k in ("scores_cpu", "scores_wall", "tick_cpu", "tick_wall", "loop_cpu", "loop_wall")
                       for q in ("p50", "p99")}
            s[side]["display_cpu_ms_per_message"] = float(np.median([r["display_cpu_ms_per_message"] for r in rs]))
            s[side]["frames_short_max"] = max(r["frames_expected"] - r["frames"] for r in rs)
            s[side]["dropped_max"] = max(r["dropped"] for r in rs)
            s[side]["ergocap_path"] = rs[0]["ergocap_path"]
    out = {"benchmark": "live_step_latency", "ticks": a.ticks, "warmup": a.warmup, "repeat": a.repeat,
           "summary_ms": summary, "runs": runs, "loadavg_1min_start_end": load, "machine": machine()}
    if a.peer is not None:
        out["peer"] = str(a.peer)
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))
    emit(out)
    return 0


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--_one":
        print(json.dumps(run_one(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]))))
    else:
        sys.exit(main())
