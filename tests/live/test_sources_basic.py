"""Source-string parser, simulated suit and replay sources."""

from __future__ import annotations

import asyncio
import math
import time

import numpy as np
import pytest

from ergocap.io import read_trial
from ergocap.live.sources import (
    FaultInjector, ReplaySource, SimSource, SourceSpecError, parse_faults, parse_source,
)
from ergocap.live.types import SensorPacket

TRIAL = "examples/upperlimb_imu_optical/trials/18_drinking"


def run(coro):
    return asyncio.run(coro)


async def collect(src, n=None, timeout=10.0):
    out: list[SensorPacket] = []

    async def go():
        async for p in src.packets():
            out.append(p)
            if n is not None and len(out) >= n:
                break

    await asyncio.wait_for(go(), timeout)
    await src.close()
    return out


@pytest.mark.parametrize("spec,cls", [
    ("sim:3", SimSource), (f"replay:{TRIAL}", ReplaySource), (f"replay:{TRIAL}@10", ReplaySource),
    (f"replay:{TRIAL}@max", ReplaySource), ("sim:1?faults=standard", FaultInjector),
])
def test_parse_source_kinds(spec, cls):
    assert isinstance(parse_source(spec), cls)


def test_parse_source_speed():
    assert parse_source(f"replay:{TRIAL}@10").speed == 10.0
    assert math.isinf(parse_source(f"replay:{TRIAL}@max").speed)


@pytest.mark.parametrize("spec", ["", "foo", "tcp:1234", "sim:x", "sim:0", "mvn-udp:99999", "mvn-udp:abc",
                                  "motion-sdk:1234", "lsl:", "sim:1?bogus=1", f"replay:{TRIAL}@fast-ish",
                                  "sim:1?faults=loss=2"])
def test_parse_source_rejects_with_forms(spec):
    with pytest.raises(SourceSpecError, match="expected one of replay:PATH"):
        parse_source(spec)


def test_sim_pacing_is_exact_100hz():
    src = SimSource(2, duration_s=0.5)
    pk = run(collect(src))
    assert len(pk) == 100
    assert src.stats.received == 100
    w0 = [p for p in pk if p.worker == "sim0"]
    assert [p.counter for p in w0] == list(range(50))
    assert np.allclose(np.diff([p.sample_time_s for p in w0]), 0.01)
    arr = np.array([p.arrival_time_s for p in w0])
    # on absolute deadlines: the 49th sample arrives 0.49 s after the first, give or take the scheduler
    assert abs((arr[-1] - arr[0]) - 0.49) < 0.03
    q = np.stack([p.quat for p in w0])
    assert q.shape == (50, 17, 4) and np.allclose(np.linalg.norm(q, axis=-1), 1.0)
    # smooth: consecutive samples within a few degrees
    dots = np.abs(np.sum(q[1:] * q[:-1], axis=-1))
    assert np.degrees(2 * np.arccos(np.clip(dots, -1, 1))).max() < 3.0
    assert np.allclose(np.linalg.norm(w0[0].acc, axis=-1), 9.81, atol=0.2)


def test_sim_unpaced_is_fast():
    t = time.perf_counter()
    pk = run(collect(SimSource(5, duration_s=10.0, realtime=False)))
    assert len(pk) == 5000 and time.perf_counter() - t < 2.0


def test_replay_recorded_rate_and_faster():
    rec = read_trial(TRIAL)
    src = ReplaySource(TRIAL, speed=1.0)
    t = time.perf_counter()
    pk = run(collect(src, n=30))
    dt = time.perf_counter() - t
    assert len(pk) == 30
    assert abs(dt - rec.time_s[29] + rec.time_s[0]) < 0.1
    np.testing.assert_array_equal(np.stack([p.quat for p in pk]), rec.quat[:30])
    assert pk[0].sensors == rec.sensor_ids
    fast = ReplaySource(TRIAL, speed=math.inf)
    t = time.perf_counter()
    allp = run(collect(fast))
    assert len(allp) == rec.n_samples and time.perf_counter() - t < 5.0


def test_replay_bad_path_is_input_error():
    from ergocap.io import InputError

    with pytest.raises(InputError):
        parse_source("replay:/nonexistent/take.csv")


def test_fault_injector_counts_and_keeps_going():
    spec = parse_faults("loss=0.1,reorder=0.05,duplicate=0.05,nan=0.05,nonunit=0.05,stop=right_forearm@0.2-0.4,seed=3")
    src = FaultInjector(SimSource(1, duration_s=1.0, realtime=False), spec)
    pk = run(collect(src))
    ex = src.stats.extra
    assert src.stats.received == 100
    assert 3 <= ex["injected_loss"] <= 20
    assert ex["injected_stopped"] == 20
    assert len(pk) == 100 - ex["injected_loss"] + ex["injected_duplicate"]
    counters = [p.counter for p in pk]
    assert counters != sorted(counters)  # reordered
    assert any(np.isnan(p.quat).any() for p in pk)
    assert any((np.abs(np.linalg.norm(p.quat, axis=-1) - 1) > 0.1).any() for p in pk)
    stopped = [p for p in pk if 0.2 <= p.sample_time_s < 0.4]
    assert stopped and all("right_forearm" not in p.sensors and len(p.sensors) == 16 for p in stopped)
    assert all("right_forearm" in p.sensors for p in pk if p.sample_time_s >= 0.4)
