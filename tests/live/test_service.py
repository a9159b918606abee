"""The service contract: token, /health, /metrics, dashboard files, WebSocket, faults, live calibration, CLI."""

from __future__ import annotations

from dataclasses import replace

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402

from ergocap.service import ServiceSettings, create_app  # noqa: E402
from ergocap.live.types import SensorPacket, SourceStats  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
EX = ROOT / "examples" / "upperlimb_imu_optical"
TOKEN = "s3cret-token-for-the-tests"
H = {"Authorization": f"Bearer {TOKEN}"}


class ListSource:
    """Packets from a list (or a callable filling a queue), as fast as taken, then wait for close."""

    def __init__(self, packets, hold=True):
        self.items = list(packets)
        self.stats = SourceStats()
        self.hold = hold
        self.closed = False
        self.extra: list = []

    async def packets(self):
        import asyncio

        for i, p in enumerate(self.items):
            self.stats.received += 1
            yield p
            if i % 50 == 49:
                await asyncio.sleep(0)
        while self.hold and not self.closed:
            while self.extra:
                self.stats.received += 1
                yield self.extra.pop(0)
            await asyncio.sleep(0.002)

    async def close(self):
        self.closed = True


@pytest.fixture(scope="module")
def calibration(tmp_path_factory):
    from ergocap.body.model import build_body_model
    from ergocap.calibration import calibrate
    from ergocap.io import load_suit, read_trial

    # The engine under test, in the DOTs' own frames: the heading stage's live = batch is
    # tests/pipeline/test_parity.py's.
    suit = replace(load_suit(EX / "suit.toml"), heading={})
    rd = lambda n: read_trial(EX / "trials" / n, format="movella_dot")  # noqa: E731
    cal = calibrate(suit, {"npose": rd("01_N_cali").window(0, 1)}, {"elbow_flexion": rd("02_eFlexCali")},
                    body=build_body_model(list(suit.segments), 1.75))
    p = tmp_path_factory.mktemp("cal") / "calibration.json"
    cal.save(p)
    return p


def _drinking_packets(n=600, worker="w1"):
    from ergocap.io import read_trial

    rec = read_trial(EX / "trials" / "18_drinking", format="movella_dot")
    out = []
    for i in range(min(n, rec.n_samples)):
        out.append(SensorPacket(worker, float(rec.time_s[i]), time.monotonic(), rec.sensor_ids, rec.quat[i], counter=i))
    return rec, out


def _settings(tmp_path, calibration=None, suit=EX / "suit.toml", **kw):
    rules = tmp_path / "rules.toml"
    rules.write_text('[[rule]]\nid = "elbow_up"\nkind = "posture"\nangle = "right_elbow_flexion"\nabove_deg = 30\n'
                     'for_s = 0.1\n')
    kw.setdefault("allowed_hosts", ("testserver",))  # the test client's Host
    return ServiceSettings(suit=suit, source="test", calibration=calibration, token=TOKEN, rules=rules, **kw)


def _plain_suit(tmp_path):
    """The example suit without its [heading] table: each DOT's own frame (packets here carry
    orientations only, which the magnetometer heading stage cannot correct)."""
    text = (EX / "suit.toml").read_text()
    a, b = text.index("[heading]"), text.index("[vcs]")
    p = tmp_path / "suit_plain.toml"
    p.write_text(text[:a] + text[b:])
    return p


def _wait(pred, timeout=10.0):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.01)
    return False


def _sensor_map(rec):
    from ergocap.io import load_suit

    suit = load_suit(EX / "suit.toml")
    return {rec.sensor_ids[c]: s for s, c in suit.match(rec).items()}


def _app(tmp_path, calibration, packets, rec, **kw):
    src = ListSource(packets)
    src.recording = rec  # the replay source exposes its take: the service maps sensor ids by file name
    app = create_app(_settings(tmp_path, calibration, **kw), source=src)
    return app, src


def test_token_health_metrics_and_websocket(tmp_path, calibration):
    rec, pk = _drinking_packets(600)
    app, src = _app(tmp_path, calibration, pk, rec)
    with TestClient(app) as c:
        svc = app.state.service
        assert c.get("/health").json()["status"] == "ok"
        for path in ("/metrics", "/api/workers", "/api/model", "/api/alerts", "/dashboard/", "/dashboard/app.js", "/"):
            assert c.get(path).status_code == 401, path
            assert c.get(path, headers={"Authorization": "Bearer nope"}).status_code == 401, path
        assert c.get("/api/workers", params={"token": "nope"}).status_code == 401
        assert _wait(lambda: svc.pipeline.stats.frames >= 600)
        m = c.get("/metrics", headers=H)
        assert m.status_code == 200 and m.headers["content-type"].startswith("text/plain")
        text = m.text
        assert "ergocap_frames_total 600" in text
        assert "ergocap_frames_dropped_total 0" in text
        assert "# TYPE ergocap_frame_latency_seconds histogram" in text
        assert 'ergocap_frame_latency_seconds_bucket{le="+Inf"} 600' in text
        assert "ergocap_frame_latency_seconds_count 600" in text
        w = c.get("/api/workers/w1", headers=H).json()
        assert w["calibrated"] and w["coverage"]["frames"] == 600
        assert w["exposure"]["right_elbow_flexion"]["covered_s"] == pytest.approx(600 / rec.rate_hz)
        assert c.get("/api/workers/nobody", headers=H).status_code == 404
        assert c.get("/api/alerts", params={"token": TOKEN}).status_code == 401  # query tokens: the page only
        alerts = c.get("/api/alerts", headers=H).json()
        assert any(a["rule"] == "elbow_up" and a["state"] == "raised" for a in alerts["recent"])
        # The page with the token as a query parameter: exchanged for the session cookie,
        # and its files load by that cookie, with no token in any URL.
        page = c.get("/dashboard/", params={"token": TOKEN})
        assert page.status_code == 200 and "app.js" in page.text and "__TOKEN__" not in page.text
        assert "?token=" not in page.text and page.history and page.history[0].status_code == 303
        assert "http://" not in page.text and "https://" not in page.text  # nothing from the network
        js = c.get("/dashboard/app.js")
        assert js.status_code == 200 and "https://" not in js.text
        assert c.get("/dashboard/..%2Fservice.py").status_code == 404
        # WebSocket: refused without the cookie or header; with the page's cookie, hello then frames and warnings.
        with pytest.raises(Exception):
            with TestClient(app).websocket_connect(f"/ws?token={TOKEN}") as ws:
                ws.receive_text()
        with c.websocket_connect("/ws") as ws:
            hello = json.loads(ws.receive_text())
            assert hello["type"] == "hello" and "right_elbow_flexion" in hello["model"]["angle_names"]
            assert hello["model"]["bones"] and hello["model"]["zones"]
            src.extra.extend(_drinking_packets(900)[1][600:])
            kinds = set()
            t_end = time.monotonic() + 10
            while time.monotonic() < t_end and not {"frame"} <= kinds:
                m = json.loads(ws.receive_text())
                kinds.add(m["type"])
                if m["type"] == "frame":
                    d = m["workers"]["w1"]
                    assert len(d["positions"]) == len(hello["model"]["point_names"])
                    assert "exposure" in d
            assert "frame" in kinds


def test_faults_keep_the_service_running(tmp_path, calibration):
    """Malformed packets, unknown sensors, NaN/non-unit quaternions, loss, duplicates: counted, never fatal."""
    rec, pk = _drinking_packets(400)
    bad = [
        SensorPacket("w1", 0.5, 0.0, rec.sensor_ids, np.zeros((2, 4)), counter=10_001),
        SensorPacket("w1", 0.5, 0.0, ("nope",), np.array([[1.0, 0, 0, 0]]), counter=5),
        "not a packet at all",
    ]
    pk = [p for i, p in enumerate(pk) if i % 10 != 7]  # 10 % loss
    pk[50].quat = pk[50].quat.copy()
    pk[50].quat[1] = np.nan
    pk[60].quat = pk[60].quat.copy()
    pk[60].quat[2] *= 3
    stream = pk[:100] + bad + pk[100:] + pk[200:210]  # and ten duplicates
    app, _ = _app(tmp_path, calibration, stream, rec)
    with TestClient(app) as c:
        svc = app.state.service
        assert _wait(lambda: svc.pipeline.stats.packets >= len(stream) - 1 or svc.source_error is not None)
        assert c.get("/health").json()["status"] == "ok"
        st = c.get("/api/stats", headers=H).json()["pipeline"]
        assert st["frames"] == 360 and st["frames_lost"] == 40
        assert st["dropped_duplicate"] == 10 and st["dropped_malformed"] >= 2 and st["dropped_unknown_sensor"] == 1
        assert st["quat_nan"] == 1 and st["quat_nonunit"] == 1
        text = c.get("/metrics", headers=H).text
        assert 'ergocap_packets_dropped_total{reason="duplicate"} 10' in text
        assert "ergocap_frames_lost_total 40" in text
        cov = c.get("/api/workers/w1", headers=H).json()["coverage"]
        assert cov["frames_lost"] == 40 and len(cov["lost_spans"]) == 40
        assert cov["segment_invalid_frames"] == {"right_upper_arm": 1, "right_forearm": 1}


def test_live_calibration_over_http(tmp_path):
    """The dashboard's calibration calls: capture N-pose and elbow flexion, finish, quality, in use."""
    from ergocap.io import read_trial

    npose = read_trial(EX / "trials" / "01_N_cali", format="movella_dot").window(0, 1)
    flex = read_trial(EX / "trials" / "02_eFlexCali", format="movella_dot")
    src = ListSource([])
    app = create_app(_settings(tmp_path, None, suit=_plain_suit(tmp_path), record=tmp_path / "rec"), source=src)
    svc = app.state.service
    svc.pipeline.sensor_segments.update(_sensor_map(npose))
    svc.pipeline.sensor_segments.update(_sensor_map(flex))
    c0 = [0]

    def feed(take, t_off):
        for i in range(take.n_samples):
            src.extra.append(SensorPacket("w1", t_off + float(take.time_s[i]), time.monotonic(), take.sensor_ids,
                                          take.quat[i], counter=c0[0]))
            c0[0] += 1

    with TestClient(app) as c:
        feed(npose, 0.0)
        assert _wait(lambda: svc.pipeline.stats.frames == npose.n_samples)
        w = "/api/workers/w1/calibration"
        st = c.post(f"{w}/start", headers=H).json()
        assert [s["name"] for s in st["steps"]] == ["npose", "elbow_flexion"]
        assert c.post(f"{w}/finish", headers=H).status_code == 422  # nothing captured yet
        for name, take, off in (("npose", npose, 10.0), ("elbow_flexion", flex, 20.0)):
            assert c.post(f"{w}/capture/{name}", headers=H).status_code == 200
            n0 = svc.pipeline.stats.frames
            feed(take, off)
            assert _wait(lambda: svc.pipeline.stats.frames == n0 + take.n_samples)
            st = c.post(f"{w}/stop", headers=H).json()
            assert {s["name"]: s["frames"] for s in st["steps"]}[name] == take.n_samples
        r = c.post(f"{w}/finish", headers=H)
        assert r.status_code == 200, r.text
        q = r.json()["quality"]
        assert q["segments"]["right_forearm"]["planarity"]["elbow_flexion"] > 0.8
        assert q["vcs"]["spread_deg"] is not None
        assert c.get("/api/workers/w1", headers=H).json()["calibrated"]
        n0 = svc.pipeline.stats.frames
        feed(flex, 40.0)
        assert _wait(lambda: svc.pipeline.stats.frames == n0 + flex.n_samples)
        snap = c.get("/api/workers/w1", headers=H).json()
        assert snap["frame"]["angles_deg"]["right_elbow_flexion"] is not None
        assert c.post(f"{w}/capture/yoga", headers=H).status_code == 422
        svc.recorder.flush()
        m = c.get("/metrics", headers=H).text
        recorded = int(next(ln.split()[1] for ln in m.splitlines() if ln.startswith("ergocap_recorder_records_total ")))
        assert recorded >= npose.n_samples + 2 * flex.n_samples  # every packet went to the journal
        assert "ergocap_recorder_write_failing 0" in m
    assert (tmp_path / "rec" / "calibration_w1.json").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_cli_serve_binds_loopback_and_records(tmp_path, calibration):
    """``ergocap serve`` end to end on the bundled replay: health, 401, metrics, a recording on disk."""
    import httpx

    port = _free_port()
    env = dict(os.environ, ERGOCAP_TOKEN=TOKEN)
    src = f"replay:{EX / 'trials' / '18_drinking'}@4"
    cmd = [sys.executable, "-m", "ergocap", "serve", "--suit", str(EX / "suit.toml"), "--calibration", str(calibration),
           "--source", src, "--port", str(port), "--record", str(tmp_path / "rec")]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        base = f"http://127.0.0.1:{port}"
        ok = False
        t_end = time.monotonic() + 60  # start-up takes ~9 s here; more on a loaded shared machine
        while time.monotonic() < t_end and proc.poll() is None:
            try:
                ok = httpx.get(f"{base}/health", timeout=0.5).json()["status"] == "ok"
                break
            except httpx.HTTPError:
                time.sleep(0.1)
        assert ok, proc.stdout.read().decode() if proc.poll() is not None else "no answer"
        assert httpx.get(f"{base}/metrics").status_code == 401
        time.sleep(1.0)
        m = httpx.get(f"{base}/metrics", headers=H)
        assert m.status_code == 200
        n = int([ln for ln in m.text.splitlines() if ln.startswith("ergocap_frames_total ")][0].split()[1])
        assert n > 100
        # Loopback only: the port is not open on another local address.
        conns = subprocess.run(["ss", "-ltn"], capture_output=True, text=True).stdout if Path("/usr/bin/ss").exists() \
            else ""
        if conns:
            assert f"127.0.0.1:{port}" in conns and f"0.0.0.0:{port}" not in conns
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
    parts = list((tmp_path / "rec").glob("part-*"))
    assert parts and sum(p.stat().st_size for p in parts) > 1000


def test_ft_stream_feeds_loads_ocra_and_torque_warnings(tmp_path, calibration):
    """A real F/T UDP stream on loopback: torque shares per frame, a torque warning, running OCRA."""
    import threading

    from ergocap.live.sources.ft import FtUdpSender

    rec, pk = _drinking_packets(400)
    cfg = tmp_path / "live.toml"
    cfg.write_text('[loads]\nft = "udp:127.0.0.1:0"\nworker = "w1"\nmass_kg = 75\n[ocra]\nchunk_frames = 25\n')
    rules = tmp_path / "rules.toml"
    rules.write_text('[[rule]]\nid = "shoulder_load"\nkind = "torque"\njoint = "right_shoulder"\nshare = 0.2\nfor_s = 0.2\n')
    src = ListSource([])
    src.recording = rec
    settings = ServiceSettings(suit=EX / "suit.toml", source="test", calibration=calibration, token=TOKEN, rules=rules,
                               pipeline_config=cfg)
    app = create_app(settings, source=src)
    stop = threading.Event()
    with TestClient(app) as c:
        svc = app.state.service
        tx = FtUdpSender(svc.ft_source.port)

        def send():  # 200 Hz, a 5 kg load hanging from the hand (bounded: at most 20 s)
            k, t_end = 0, time.monotonic() + 20
            while not stop.is_set() and time.monotonic() < t_end:
                tx.send([0.0, 0.0, -49.0], [0.0, 0.0, 0.0], counter=k)
                k += 1
                time.sleep(0.005)

        th = threading.Thread(target=send, daemon=True)
        th.start()
        try:
            tx.send_raw(b"\x00" * 5)  # malformed: counted, dropped
            assert _wait(lambda: svc.loads_stage.hold("w1").samples > 0)
            now = time.monotonic()
            src.extra.extend(SensorPacket("w1", p.sample_time_s, now + 0.0, p.sensors, p.quat, counter=p.counter) for p in pk)
            assert _wait(lambda: svc.pipeline.stats.frames >= 400, timeout=20)
        finally:
            stop.set()
            th.join(5)
            tx.close()
        w = svc.pipeline.workers["w1"]
        share = w.last.scores.get("torque_share:right_shoulder")
        assert share is not None and share > 0.2
        assert any(a.rule == "shoulder_load" and a.state == "raised" for a in svc.alerts.recent)
        d = c.get("/api/workers/w1", headers=H).json()
        assert d["ocra"]["right"]["posture"]["multiplier"] is not None
        assert d["ocra"]["right"]["force"]["frames"] > 0 and d["scores"]["ocra_fom:right"] <= 1.0
        m = c.get("/metrics", headers=H).text
        assert 'ergocap_ft_dropped_total{reason="malformed"} 1' in m
        assert "ergocap_ft_samples_total" in m


def test_ft_flag_enables_the_loads_stage_without_a_config(calibration):
    """--ft (ServiceSettings.ft) alone sets up the loads stage and opens the F/T stream."""
    rec, _ = _drinking_packets(10)
    src = ListSource([])
    src.recording = rec
    settings = ServiceSettings(suit=EX / "suit.toml", source="test", calibration=calibration, token=TOKEN,
                               ft="udp:127.0.0.1:0")
    app = create_app(settings, source=src)
    with TestClient(app):
        svc = app.state.service
        assert svc.loads_stage is not None
        assert svc.ft_source is not None and svc.ft_source.port > 0
