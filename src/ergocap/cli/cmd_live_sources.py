"""CLI of the live sources: ``simulate-suit``, ``record``, ``export-recording``."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path
from typing import Optional

import typer

from ..errors import ErgocapError
from ._common import console, errors, warn
from ._common import fail as _fail
from .main import app


@app.command("simulate-suit")
def simulate_suit(
    protocol: str = typer.Option("mvn", "--protocol", help="mvn (UDP, MXTP02), motion-sdk (TCP server, Configurable) or lsl."),
    port: Optional[int] = typer.Option(None, "--port", help="UDP port to send to (mvn, default 9763) or first TCP port to serve (motion-sdk, default 32076; one port per worker)."),
    host: str = typer.Option("127.0.0.1", "--host", help="Destination (mvn) or bind address (motion-sdk)."),
    workers: int = typer.Option(1, "--workers", min=1, help="Simulated suits (MVN avatars, Motion SDK ports, LSL streams)."),
    rate_hz: float = typer.Option(100.0, "--rate", help="Samples per second per suit."),
    duration_s: Optional[float] = typer.Option(None, "--duration", help="Seconds to send (default: until interrupted)."),
    faults: str = typer.Option("none", "--faults", help="none, standard, or loss=0.1,reorder=0.05,duplicate=..,nan=..,nonunit=..,oversize=..,malformed=..,stop=SENSOR@T0-T1,seed=N."),
    name: str = typer.Option("ergocap-sim", "--name", help="LSL stream name (worker i gets NAME-i when several)."),
    wait_s: float = typer.Option(10.0, "--wait", help="motion-sdk / lsl: seconds to wait for a client before sending."),
    as_json: bool = typer.Option(False, "--json", help="The summary is JSON on stdout (always; accepted like every command's --json)."),
) -> None:
    """Send simulated 17-IMU suits to 127.0.0.1 for tests and load; prints a JSON summary."""
    from ..live.sources.faults import FaultInjector, parse_faults, wire_garbage
    from ..live.sources.sim import SimSource

    try:
        spec = parse_faults(faults)
    except ValueError as e:
        _fail(str(e))
    sim = SimSource(workers, rate_hz=rate_hz)
    injectors = [FaultInjector(sim, spec) for _ in range(workers)]
    for i, inj in enumerate(injectors):
        inj._rng.seed(spec.seed + i)
    import random  # imported here, not at the top: every command imports this module

    rng = random.Random(spec.seed + 1000)
    counts = {"samples": 0, "messages": 0, "oversize": 0, "malformed": 0}
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__("now", True))

    if protocol == "mvn":
        from ..live.sources.mvn import DEFAULT_PORT, MVN_MAX_BYTES, MvnSender

        tx = MvnSender(port or DEFAULT_PORT, host)

        def send(w: int, pkts) -> None:
            for p in pkts:
                for d in tx.send(p, avatar=w):
                    counts["messages"] += 1
                    if (spec.oversize or spec.malformed) and rng.random() < spec.oversize + spec.malformed:
                        kind, bad = wire_garbage(rng, d, MVN_MAX_BYTES)
                        tx.send_raw(bad)
                        counts[kind] += 1
        close = tx.close
    elif protocol == "motion-sdk":
        from ..live.sources.motion_sdk import DEFAULT_PORT as MPORT, MotionSdkServer, encode_message
        from ..live.sources._base import MAX_MESSAGE_BYTES

        base = MPORT if port is None else port
        servers = [MotionSdkServer(base + i if base else 0, host) for i in range(workers)]
        console.print(json.dumps({"ports": [s.port for s in servers]}))
        t0 = time.monotonic()
        while any(s.n_clients == 0 for s in servers) and time.monotonic() - t0 < wait_s:
            time.sleep(0.02)
        keys = list(range(1, 18))

        def send(w: int, pkts) -> None:
            for p in pkts:
                servers[w].send(keys, p.quat, p.acc, p.gyr)
                counts["messages"] += 1
                if (spec.oversize or spec.malformed) and rng.random() < spec.oversize + spec.malformed:
                    if rng.random() < spec.oversize / max(spec.oversize + spec.malformed, 1e-12):
                        servers[w].send_raw(encode_message(bytes(MAX_MESSAGE_BYTES + 1)))
                        counts["oversize"] += 1
                    else:
                        servers[w].send_raw(encode_message(b"\x01\x00\x00\x00\xff\xff\x00\x00"))
                        counts["malformed"] += 1

        def close() -> None:
            for s in servers:
                s.close()
    elif protocol == "lsl":
        from ..live.sources.lsl import LslSuitOutlet

        outs = [LslSuitOutlet(name if workers == 1 else f"{name}-{i}", sim.suit.sensors, rate_hz, worker=sim.workers[i])
                for i in range(workers)]
        t0 = time.monotonic()
        while not all(o.have_consumers() for o in outs) and time.monotonic() - t0 < wait_s:
            time.sleep(0.02)

        def send(w: int, pkts) -> None:
            for p in pkts:
                outs[w].send(p)
                counts["messages"] += 1

        def close() -> None:
            pass
    else:
        _fail(f"--protocol {protocol!r}: expected mvn, motion-sdk or lsl")

    n_total = None if duration_s is None else int(round(duration_s * rate_hz))
    t0 = time.perf_counter()
    k = 0
    try:
        while not stop["now"] and (n_total is None or k < n_total):
            delay = t0 + k / rate_hz - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            now = time.monotonic()
            for w in range(workers):
                p = sim.make_packet(w, k, now)
                counts["samples"] += 1
                send(w, injectors[w].apply(p))
            k += 1
    except KeyboardInterrupt:
        pass
    finally:
        close()
    summary = {"protocol": protocol, "workers": workers, "rate_hz": rate_hz, **counts,
               "injected": dict(sim.stats.extra)}
    print(json.dumps(summary), flush=True)


@app.command("record")
def record(
    source: str = typer.Option(..., "--source", help="replay:PATH[@SPEED], mvn-udp:PORT, motion-sdk:HOST:PORT, lsl:NAME, sim:N_WORKERS."),
    output: Path = typer.Option(..., "-o", "--output", help="Recording folder (created; an existing one is continued)."),
    duration_s: Optional[float] = typer.Option(None, "--duration", help="Seconds to record (default: until interrupted)."),
    rotate_min: float = typer.Option(10.0, "--rotate-min", help="Start a new part file every N minutes."),
    fmt: str = typer.Option("ecr", "--format", help="ecr (append-only parts) or parquet (each closed part converted "
                            "to a Parquet archive by worker/date/hour; the same crash safety)."),
    as_json: bool = typer.Option(False, "--json", help="The start line is JSON on stdout (always; accepted like every command's --json)."),
) -> None:
    """Record a live source to disk (append-only, survives SIGKILL) without the pipeline."""
    import asyncio

    from ..live.recorder import Recorder
    from ..live.sources import SourceSpecError, parse_source

    try:
        src = parse_source(source)
    except ErgocapError as e:
        _fail(str(e), e.exit_code)
    except (SourceSpecError, OSError) as e:
        _fail(str(e))
    if fmt not in ("ecr", "parquet"):
        _fail(f"--format {fmt!r}: expected ecr or parquet")
    rec = Recorder(output, rotate_s=rotate_min * 60.0, meta={"source": source}, archive="parquet" if fmt == "parquet" else None)
    rec.write_event("start", {"source": source})

    async def run() -> None:
        loop = asyncio.get_running_loop()
        done = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, done.set)

        async def pump() -> None:
            async for p in src.packets():
                rec.write_packet(p)

        task = asyncio.create_task(pump())
        waiters = [task, asyncio.create_task(done.wait())]
        if duration_s is not None:
            waiters.append(asyncio.create_task(asyncio.sleep(duration_s)))
        print(json.dumps({"recording": str(output), "pid": __import__("os").getpid()}), flush=True)
        await asyncio.wait(waiters, return_when=asyncio.FIRST_COMPLETED)
        await src.close()
        for t in waiters:
            t.cancel()

    try:
        asyncio.run(run())
    finally:
        st = src.stats
        rec.write_event("stop", {"received": st.received, "dropped_oversize": st.dropped_oversize,
                                 "dropped_malformed": st.dropped_malformed,
                                 "dropped_unknown_sensor": st.dropped_unknown_sensor, "extra": st.extra})
        rec.close()
    console.print(f"{rec.packets} packets → {output} ({rec.bytes_written / 1e6:.1f} MB)")
    for name, err in rec.archive_failures.items():  # the data is kept: the journal part stays readable
        warn(f"{output / name}: not converted to the Parquet archive ({err}); kept as a journal part, "
             "read like the archive (a later `record` in this folder tries again)")
    if rec.error is not None:
        warn(f"{output}: the last write failed ({rec.error}); records still queued at exit were lost")


@app.command("export-recording")
def export_recording(
    directory: Path = typer.Argument(..., metavar="DIR", help="Live recording folder."),
    output: Path = typer.Option(..., "-o", "--output", help="trial.parquet (opens with every batch command)."),
    worker: Optional[str] = typer.Option(None, "--worker", help="Worker to export (needed when there are several)."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON on stdout."),
) -> None:
    """Export one worker of a live recording as a Parquet take for the batch commands."""
    from ..io import write_recording_parquet
    from ..io.live_recording import read_live_recording_trial

    try:
        r = read_live_recording_trial(directory, worker=worker)
    except ErgocapError as e:
        _fail(str(e), e.exit_code)
    if output.suffix != ".parquet":
        _fail(f"-o {output}: expected a .parquet file")
    with errors():  # an output that is a folder or cannot be written: one line, exit 2
        output.parent.mkdir(parents=True, exist_ok=True)
        write_recording_parquet(output, r)
    gaps = int((~r.valid).sum())
    console.print(
        f"worker {r.source['worker']}: {r.n_samples} samples × {len(r.sensor_ids)} sensors at {r.rate_hz:.1f} Hz → {output}"
        + (f" ({gaps} sensor-samples missing, {r.source['duplicates']} duplicates dropped)" if gaps or r.source["duplicates"] else "")
    )
    if as_json:
        from ._common import emit_json

        emit_json({"output": str(output), "worker": r.source["worker"], "samples": r.n_samples,
                   "sensors": list(r.sensor_ids), "rate_hz": r.rate_hz, "missing_sensor_samples": gaps,
                   "duplicates_dropped": r.source["duplicates"]})
