"""ergocap simulate-suit → sources over loopback, and ergocap record."""

from __future__ import annotations

import asyncio
import json
import socket
import subprocess
import sys

from typer.testing import CliRunner

from ergocap.cli.main import app
from ergocap.io.live_recording import read_live_recording
from ergocap.live.sources import motion_sdk, mvn


async def drain(src, proc, timeout=15.0):
    got = []

    async def go():
        async for p in src.packets():
            got.append(p)

    task = asyncio.create_task(go())
    out, err = await asyncio.wait_for(asyncio.to_thread(proc.communicate), timeout)
    await asyncio.sleep(0.2)
    await src.close()
    task.cancel()
    assert proc.returncode == 0, err
    return got, json.loads(out.strip().splitlines()[-1])


def sim_cmd(*args):
    return subprocess.Popen([sys.executable, "-m", "ergocap", "simulate-suit", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_simulate_suit_mvn_with_faults_is_counted_by_the_source():
    async def main():
        src = mvn.MvnUdpSource(0)
        proc = sim_cmd("--protocol", "mvn", "--port", str(src.port), "--workers", "2", "--duration", "0.6",
                       "--faults", "loss=0.1,oversize=0.03,malformed=0.03,seed=5")
        got, summary = await drain(src, proc)
        return src, got, summary

    src, got, s = asyncio.run(main())
    assert s["samples"] == 120 and {p.worker for p in got} == {"mvn0", "mvn1"}
    assert len(got) == s["messages"] == 120 - s["injected"]["injected_loss"]
    kernel = src.kernel_drops() or 0  # what the socket filter dropped before it was read
    assert src.stats.dropped_oversize == s["oversize"] and src.stats.dropped_malformed + kernel == s["malformed"]
    assert s["oversize"] + s["malformed"] > 0


def test_simulate_suit_motion_sdk_serves_a_client():
    with socket.socket() as t:
        t.bind(("127.0.0.1", 0))
        port = t.getsockname()[1]

    async def main():
        proc = sim_cmd("--protocol", "motion-sdk", "--port", str(port), "--duration", "0.4")
        src = motion_sdk.MotionSdkSource("127.0.0.1", port, retry_s=0.1)
        got, summary = await drain(src, proc)
        return src, got, summary

    src, got, s = asyncio.run(main())
    assert s["messages"] == 40 and len(got) == 40
    assert got[0].sensors == tuple(str(k) for k in range(1, 18)) and got[0].acc is not None


def test_record_command_writes_a_readable_recording(tmp_path):
    d = tmp_path / "rec"
    res = CliRunner().invoke(app, ["record", "--source", "sim:2", "-o", str(d), "--duration", "0.3"])
    assert res.exit_code == 0, res.output
    data = read_live_recording(d)
    assert set(data.workers) == {"sim0", "sim1"} and 50 <= len(data.packets) <= 70
    ev = [e.data["event"] for e in data.events]
    assert ev[0] == "start" and ev[-1] == "stop"


def test_record_rejects_a_bad_source(tmp_path):
    res = CliRunner().invoke(app, ["record", "--source", "carrier-pigeon:3", "-o", str(tmp_path / "x")])
    assert res.exit_code == 2 and "expected one of" in res.output
