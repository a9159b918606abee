"""``ergocap serve --engine ray``: the workers' live pipelines as Ray actors, behind the same service.

The same service (:class:`LiveService`) on the same packets with each engine: the Ray
actors give every worker the frames, angles, exposure and running OCRA figures of the
local engine, and the HTTP face (``/metrics``, ``/api/workers``, the worker snapshot)
works unchanged. One Ray cluster for the module, in a loopback-only network namespace.
"""

from __future__ import annotations

import asyncio
import os
import time

import numpy as np
import pytest
from fastapi.testclient import TestClient

from ergocap.errors import ConfigError
from ergocap.live.types import SensorPacket, SourceStats
from ergocap.service import ServiceSettings, create_app
from ergocap.service.live_service import LiveService

from .conftest import EX, T

TOKEN = "fleet-test-token-0123"  # 16 characters at least (the service refuses shorter tokens)
H = {"Authorization": f"Bearer {TOKEN}"}
WORKERS = ("w1", "w2", "w3")


class ListSource:
    """The packets of a list, as fast as the service takes them (then it waits, or ends)."""

    def __init__(self, packets, recording, hold: bool):
        self.items, self.recording, self.hold = list(packets), recording, hold
        self.stats = SourceStats()
        self.closed = False

    async def packets(self):
        for i, p in enumerate(self.items):
            self.stats.received += 1
            yield p
            if i % 40 == 39:
                await asyncio.sleep(0)
        while self.hold and not self.closed:
            await asyncio.sleep(0.01)

    async def close(self):
        self.closed = True


def _packets(n: int = 500):
    from ergocap.io import read_trial

    rec = read_trial(T / "18_drinking", format="movella_dot")
    out = []
    for i in range(n):  # three suits streaming together, interleaved frame by frame
        for k, w in enumerate(WORKERS):
            j = (i + 97 * k) % rec.n_samples  # each worker a different part of the take
            # with the raw samples: the suit's heading method (magnetometer) needs them to give angles
            out.append(SensorPacket(w, i / rec.rate_hz, time.monotonic(), rec.sensor_ids, rec.quat[j], counter=i,
                                    acc=rec.acc[j], gyr=rec.gyr[j], mag=rec.mag[j]))
    return rec, out


def _settings(calibration, engine: str, **extra) -> ServiceSettings:
    s = ServiceSettings(suit=EX / "suit.toml", source="test", calibration=calibration, token=TOKEN)
    s.extra.update(engine=engine, **extra)
    return s


def _run(calibration, engine: str):
    rec, pk = _packets()
    svc = LiveService(_settings(calibration, engine, ray_actors=2), source=ListSource(pk, rec, hold=False))
    frames = []
    svc.on_frames.append(frames.extend)
    asyncio.run(svc.run_source())
    return svc, frames


def test_actors_give_the_local_engines_numbers(ray_cluster, calibration_file):
    local, f_local = _run(calibration_file, "local")
    remote, f_ray = _run(calibration_file, "ray")
    try:
        pl = remote.pipeline
        assert len(pl.actors) == 2 and os.getpid() not in pl.actor_pids  # the work is in other processes
        assert sorted(pl._assign.values()) == [0, 0, 1]  # three workers over two actors
        assert len(f_ray) == len(f_local) == 3 * 500
        assert remote.pipeline.stats.frames == local.pipeline.stats.frames == 1500
        key = lambda f: (f.worker, f.counter)  # noqa: E731
        assert np.isfinite(np.array([f.angles_rad for f in f_local])).mean() > 0.95  # angles, not NaN = NaN
        for a, b in zip(sorted(f_local, key=key), sorted(f_ray, key=key)):
            assert key(a) == key(b)
            np.testing.assert_allclose(b.angles_rad, a.angles_rad, atol=1e-12, equal_nan=True)
            assert b.scores.keys() == a.scores.keys()
        for w in WORKERS:
            lw, rw = local.pipeline.workers[w], remote.pipeline.workers[w]
            assert (rw.frames, rw.frames_lost, rw.last.counter) == (lw.frames, lw.frames_lost, lw.last.counter)
            np.testing.assert_array_equal(rw.exposure().zone_frames, lw.exposure().zone_frames)
            assert rw.ocra.keys() == lw.ocra.keys() and rw.ocra
            for limb in lw.ocra:
                for k, v in lw.ocra[limb].items():
                    if isinstance(v, float):
                        assert rw.ocra[limb][k] == pytest.approx(v, abs=1e-12, nan_ok=True), (limb, k)
            assert rw.model.angle_names == lw.model.angle_names
            # what the dashboard shows of the heading method: the same warnings and error
            assert rw.heading.warnings() == lw.heading.warnings() and rw.heading_error == lw.heading_error
        # The warning rules saw the same frames: the same warnings, raised at the same sample times.
        sig = lambda s: sorted((a.worker, a.rule, a.state, a.t) for a in s.alerts.recent)  # noqa: E731
        assert sig(remote) == sig(local)
    finally:
        remote.pipeline.close()


def test_the_http_face_is_the_same(ray_cluster, calibration_file):
    rec, pk = _packets(300)
    app = create_app(_settings(calibration_file, "ray"), source=ListSource(pk, rec, hold=True))
    svc = app.state.service
    with TestClient(app) as c:
        t_end = time.monotonic() + 60
        while svc.pipeline.stats.frames < 900 and time.monotonic() < t_end:
            time.sleep(0.05)
        m = c.get("/metrics", headers=H).text
        assert "ergocap_frames_total 900" in m and "ergocap_workers 3" in m
        assert "ergocap_frame_latency_seconds_count 900" in m
        ws = c.get("/api/workers", headers=H).json()["workers"]
        assert sorted(w["worker"] for w in ws) == list(WORKERS) and all(w["calibrated"] for w in ws)
        snap = c.get("/api/workers/w2", headers=H).json()  # from the worker's actor
        assert snap["coverage"]["frames"] == 300 and snap["frame"]["angles_deg"]["right_elbow_flexion"] is not None
        assert c.get("/api/workers/nobody", headers=H).status_code == 404
        frame = svc.display_frame()
        assert set(frame["workers"]) == set(WORKERS) and "exposure" in frame["workers"]["w1"]
    assert svc.pipeline.actors == []  # the service's stop ended its actors


def test_the_loads_stage_is_refused_with_ray(ray_cluster, calibration_file):
    rec, pk = _packets(10)
    s = _settings(calibration_file, "ray", ray_actors=1)
    s.ft = "udp:127.0.0.1:0"  # an F/T stream: the live loads stage, which the actors do not run
    with pytest.raises(ConfigError, match="--engine ray does not run the live loads stage"):
        LiveService(s, source=ListSource(pk, rec, hold=False))
