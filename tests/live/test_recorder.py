"""Append-only recording: round trip, rotation, damaged files, SIGKILL, and the batch path."""

from __future__ import annotations

import asyncio
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ergocap.io import read_recording_parquet, read_trial
from ergocap.io.live_recording import MAGIC, read_live_recording, read_live_recording_trial
from ergocap.live.recorder import Recorder
from ergocap.live.sources import FaultInjector, FaultSpec, ReplaySource, SimSource
from ergocap.live.sources import mvn


def record_sim(directory, seconds=1.0, workers=2, faults=True, **kw):
    src = SimSource(workers, duration_s=seconds, realtime=False)
    if faults:
        src = FaultInjector(src, FaultSpec.standard(seed=4))
    sent = []

    async def go():
        with Recorder(directory, **kw) as rec:
            async for p in src.packets():
                rec.write_packet(p)
                sent.append(p)
            rec.write_warning({"rule": "trunk_flexion", "value_deg": 61.0, "worker": "sim0", "q": np.ones(2)})
            rec.write_calibration({"worker": "sim0", "pose": "npose", "spread_deg": 1.2})
        return rec

    rec = asyncio.run(go())
    return rec, sent


def same_packet(a, b):
    assert (a.worker, a.sensors, a.counter, a.segment_level, a.raw) == (b.worker, b.sensors, b.counter, b.segment_level, b.raw)
    assert a.sample_time_s == b.sample_time_s and a.arrival_time_s == b.arrival_time_s
    np.testing.assert_array_equal(a.quat, b.quat)  # NaN and non-unit rows exactly as received
    for x, y in ((a.acc, b.acc), (a.gyr, b.gyr)):
        assert (x is None) == (y is None)
        if x is not None:
            np.testing.assert_array_equal(x, y)


def test_round_trip_every_packet_and_event(tmp_path):
    rec, sent = record_sim(tmp_path / "r")
    data = read_live_recording(tmp_path / "r")
    assert len(data.packets) == len(sent) == rec.packets
    for a, b in zip(data.packets, sent):
        same_packet(a, b)
    assert data.warnings[0]["rule"] == "trunk_flexion" and data.warnings[0]["q"] == [1.0, 1.0]
    assert data.calibrations[0]["pose"] == "npose" and data.skipped_bytes == {}
    assert data.manifest["format"] == "ergocap-live-recording"


def test_wire_packets_are_stored_as_float32_losslessly(tmp_path):
    stats = mvn.MvnAssembler.__init__  # noqa: F841 - just to show the source of the packets
    from ergocap.live.types import SourceStats

    asm = mvn.MvnAssembler(SourceStats())
    sim = SimSource(1)
    pk = [asm.feed(d, float(k)) for k, d in enumerate(mvn.iter_sample_datagrams(sim.make_packet(0, k, 0) for k in range(20)))]
    with Recorder(tmp_path / "m") as rec:
        for p in pk:
            rec.write_packet(p)
    back = read_live_recording(tmp_path / "m").packets
    for a, b in zip(back, pk):
        same_packet(a, b)
    size = sum(f.stat().st_size for f in (tmp_path / "m").glob("part-*"))
    assert size < 20 * (17 * 4 * 4 + 24 + 17 * 32 + 100)  # float32 values, plus the raw datagram


def test_rotation_parts_each_readable_alone(tmp_path):
    d = tmp_path / "rot"
    src = SimSource(1, duration_s=0.8)  # paced: 0.8 s of wall time

    async def go():
        with Recorder(d, rotate_s=0.25, flush_s=0.05) as rec:
            async for p in src.packets():
                rec.write_packet(p)

    asyncio.run(go())
    parts = sorted(d.glob("part-*.ecr"))
    assert len(parts) >= 3
    total = 0
    for i, part in enumerate(parts):
        alone = tmp_path / f"alone{i}"
        alone.mkdir()
        (alone / part.name).write_bytes(part.read_bytes())
        n = len(read_live_recording(alone).packets)
        total += n
    assert total == 80 == len(read_live_recording(d).packets)
    assert [p.counter for p in read_live_recording(d).packets] == list(range(80))


def test_damaged_files_lose_only_the_damaged_records(tmp_path):
    d = tmp_path / "dmg"
    rec, sent = record_sim(d, seconds=0.5, workers=1, faults=False)
    part = sorted(d.glob("part-*.ecr"))[0]
    b = bytearray(part.read_bytes())
    mid = len(b) // 2
    b[mid:mid + 5] = b"\x00\xff\x00\xff\x00"  # corrupt one record in the middle
    part.write_bytes(bytes(b[:-37]))  # and tear the tail, as a crash mid-write would
    data = read_live_recording(d)
    n = len(data.packets)
    assert len(sent) - 3 <= n < len(sent)
    assert data.skipped_bytes[part.name] > 0
    got = {p.counter for p in data.packets}
    assert got <= {p.counter for p in sent}
    # a part whose magic never reached the disk is still read
    empty = d / "part-000099.ecr"
    empty.write_bytes(b"")
    assert len(read_live_recording(d).packets) == n


def test_read_trial_and_export_open_a_recording_in_the_batch_path(tmp_path):
    d = tmp_path / "one"
    rec, sent = record_sim(d, seconds=2.5, workers=1, faults=True)
    r = read_trial(d)
    assert r.source["format"] == "live_recording" and r.source["worker"] == "sim0"
    assert r.sensor_ids[0] == "pelvis" and len(r.sensor_ids) == 17
    assert math.isclose(r.rate_hz, 100.0, rel_tol=1e-6)
    got = {p.counter for p in sent}
    k0, k1 = min(got), max(got)
    assert r.packet_counter.tolist() == list(range(k0, k1 + 1))  # lost samples are gap rows
    lost = set(range(k0, k1 + 1)) - got
    assert lost and all(not r.valid[k - k0].any() for k in lost)
    assert r.source["duplicates"] > 0 and r.source["rejected_quaternions"] > 0
    j = r.index("right_forearm")  # the sensor that stopped from 1 s to 2 s, then came back
    t = r.time_s + k0 / 100.0
    assert not r.valid[(t >= 1.0) & (t < 2.0), j].any() and r.valid[t >= 2.0, j].mean() > 0.8
    ok = r.valid
    assert np.allclose(np.linalg.norm(r.quat[ok], axis=-1), 1.0)
    # export to Parquet with the CLI; the batch readers open it
    from typer.testing import CliRunner

    from ergocap.cli.main import app

    out = tmp_path / "trial.parquet"
    res = CliRunner().invoke(app, ["export-recording", str(d), "-o", str(out)])
    assert res.exit_code == 0, res.output
    back = read_trial(out)
    np.testing.assert_array_equal(back.quat, r.quat)
    # several workers: a clear error that says how to choose
    d2 = tmp_path / "two"
    record_sim(d2, seconds=0.2, workers=2, faults=False)
    from ergocap.io import InputError

    with pytest.raises(InputError, match="--worker sim0"):
        read_trial(d2)
    assert read_live_recording_trial(d2, worker="sim1").source["worker"] == "sim1"
    res = CliRunner().invoke(app, ["export-recording", str(d2), "--worker", "sim1", "-o", str(tmp_path / "w1.parquet")])
    assert res.exit_code == 0, res.output


def test_replay_of_a_recording_yields_what_was_received(tmp_path):
    d = tmp_path / "rp"
    rec, sent = record_sim(d, seconds=0.3, workers=2, faults=True)

    async def go():
        src = ReplaySource(d, speed=math.inf)
        return [p async for p in src.packets()]

    back = asyncio.run(go())
    assert len(back) == len(sent)
    for a, b in zip(back, sent):
        assert (a.worker, a.counter, a.sensors) == (b.worker, b.counter, b.sensors)
        np.testing.assert_array_equal(a.quat, b.quat)


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_sigkill_loses_at_most_the_last_second(tmp_path):
    """A real process recording a simulated suit over UDP, killed with SIGKILL mid-stream."""
    d = tmp_path / "killed"
    port = _free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "ergocap", "record", "--source", f"mvn-udp:{port}", "-o", str(d)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        line = proc.stdout.readline()  # printed once the socket is bound and the pump runs
        assert json.loads(line)["pid"] == proc.pid, proc.stderr.read()
        tx = mvn.MvnSender(port)
        sim = SimSource(1)
        n, rate = 300, 100.0
        t0 = time.perf_counter()
        for k in range(n):  # 3 s at 100 Hz
            delay = t0 + k / rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            tx.send(sim.make_packet(0, k, 0.0))
        time.sleep(0.005)  # let the last datagram reach the receiver
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(5)
        assert proc.returncode == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
    data = read_live_recording(d)
    got = [p.counter for p in data.packets]
    lost = n - len(got)
    print(f"SIGKILL: sent {n}, recorded {len(got)}, lost {lost} (≤ 100 allowed: one second at 100 Hz)")
    assert got == list(range(len(got)))  # a prefix, in order, nothing garbled
    assert 0 <= lost <= 100
    # still opens in the batch path
    r = read_trial(d)
    assert r.n_samples == len(got) and r.source["segment_level"]
    for f in d.glob("part-*.ecr"):
        assert f.read_bytes().startswith(MAGIC)
