"""Warning rules, and their delivery over MQTT (a real mosquitto broker) and LSL markers."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from ergocap.body.model import build_body_model
from ergocap.io import Suit
from ergocap.live.alerts import Alert, AlertEngine, CallbackSink, load_rules, rules_from_dicts
from ergocap.live import LivePipeline, LiveConfig, identity_calibration
from ergocap.live.types import SensorPacket
from ergocap.rotations import from_axis_angle, identity

SEGS = ("chest", "right_upper_arm", "right_forearm")


def _pipeline():
    suit = Suit(name="t", segments={s: s for s in SEGS}, vcs_segment="chest")
    body = build_body_model(list(SEGS), 1.75)
    return LivePipeline(suit, body, identity_calibration(SEGS, "TRF"), LiveConfig(rate_hz=100.0))


def _frames(pl, flex_deg, start=0):
    """Frames whose right shoulder flexion is ``flex_deg`` (NaN = a gap in the upper-arm sensor)."""
    out = []
    for i, a in enumerate(flex_deg):
        q = np.stack([identity(), from_axis_angle([0, 1.0, 0], -np.radians(a if a == a else 0)), identity()])  # arm forward
        if a != a:
            q[1] = np.nan
        out += pl.push(SensorPacket("w1", (start + i) / 100, 0.0, SEGS, q, counter=start + i))
    return out


def test_posture_rule_raises_after_its_duration_and_clears_with_hysteresis():
    pl = _pipeline()
    eng = AlertEngine(rules_from_dicts([{"id": "r", "kind": "posture", "angle": "right_shoulder_flexion",
                                         "above_deg": 60, "for_s": 0.5, "clear": 50}]))
    w = pl.workers.setdefault("w1", pl.worker("w1"))
    seq = [0] * 10 + [70] * 49 + [70] * 30 + [55] * 10 + [40] * 5
    got = []
    for f in _frames(pl, seq):
        got += eng.evaluate(w, [f])
    assert [a.state for a in got] == ["raised", "cleared"]
    assert got[0].sample_time_s == pytest.approx(0.10 + 0.50)  # since 0.10 s, raised 0.5 s later
    assert got[0].since_s == pytest.approx(0.10)
    assert got[1].sample_time_s == pytest.approx((10 + 79 + 10) / 100)  # 55° is above the 50° clear level
    assert eng.active() == []


def test_gap_does_not_count_as_time_beyond():
    pl = _pipeline()
    eng = AlertEngine(rules_from_dicts([{"id": "r", "kind": "posture", "angle": "right_shoulder_flexion",
                                         "above_deg": 60, "for_s": 0.3}]))
    w = pl.worker("w1")
    seq = [70] * 20 + [float("nan")] * 5 + [70] * 20  # never 0.3 s in one unbroken run
    got = []
    for f in _frames(pl, seq):
        got += eng.evaluate(w, [f])
    assert got == []


def test_exposure_rule_on_share_of_covered_time():
    pl = _pipeline()
    eng = AlertEngine(rules_from_dicts([{"id": "e", "kind": "exposure", "angle": "right_shoulder_flexion",
                                         "beyond_deg": 60, "max_share": 0.25, "min_time_s": 1.0}]))
    w = pl.worker("w1")
    seq = [70] * 40 + [0] * 60 + [70] * 10  # 40 % beyond after 1 s of covered time
    got = []
    for f in _frames(pl, seq):
        got += eng.evaluate(w, [f])
    assert [a.state for a in got] == ["raised"]
    assert got[0].sample_time_s == pytest.approx(0.99) and got[0].value == pytest.approx(0.40)


def test_score_and_torque_rules_read_frame_scores():
    pl = _pipeline()
    eng = AlertEngine(rules_from_dicts([{"id": "s", "kind": "score", "score": "rula", "above": 4, "for_s": 0.0},
                                        {"id": "t", "kind": "torque", "joint": "right_elbow", "share": 0.8}]))
    w = pl.worker("w1")
    fs = _frames(pl, [0, 0, 0])
    fs[1].scores.update(rula=5.0, **{"torque_share:right_elbow": 0.9})
    fs[2].scores.update(rula=3.0, **{"torque_share:right_elbow": 0.5})
    got = eng.evaluate(w, fs)
    assert [(a.rule, a.state) for a in got] == [("s", "raised"), ("t", "raised"), ("s", "cleared"), ("t", "cleared")]


def test_rules_file_errors_name_the_rule(tmp_path):
    p = tmp_path / "rules.toml"
    p.write_text('[[rule]]\nid = "a"\nkind = "posture"\nangle = "trunk_flexion"\nabove_deg = 45\nfor_s = 2\n')
    (r,) = load_rules(p)
    assert r.threshold == 45 and r.for_s == 2 and r.describe() == "Trunk flexion above 45° for more than 2 s"  # words, not keys
    p.write_text('[[rule]]\nid = "a"\nkind = "posture"\nangle = "trunk_flexion"\n')
    with pytest.raises(ValueError, match=r"rule\[0\] \(a\): missing 'above_deg'"):
        load_rules(p)
    p.write_text('[[rule]]\nkind = "vibes"\n')
    with pytest.raises(ValueError, match="kind"):
        load_rules(p)
    j = tmp_path / "rules.json"
    j.write_text(json.dumps({"rules": [{"kind": "score", "score": "reba", "above": 7}]}))
    assert load_rules(j)[0].target == "reba"


def test_broken_sink_never_stops_the_engine():
    pl = _pipeline()

    def boom(a):
        raise RuntimeError("broker down")

    seen: list[Alert] = []
    eng = AlertEngine(rules_from_dicts([{"id": "r", "kind": "posture", "angle": "right_shoulder_flexion",
                                         "above_deg": 10}]), [CallbackSink(boom), CallbackSink(seen.append)])
    eng.evaluate(pl.worker("w1"), _frames(pl, [20, 20]))
    assert eng.sink_errors == 1 and len(seen) == 1


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def mosquitto(tmp_path):
    exe = shutil.which("mosquitto") or ("/usr/sbin/mosquitto" if Path("/usr/sbin/mosquitto").exists() else None)
    if exe is None:
        pytest.skip("mosquitto binary not found (apt-get install -y mosquitto; tests/live/setup_ci.sh)")
    port = _free_port()
    conf = tmp_path / "mosquitto.conf"
    conf.write_text(f"listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\n")
    proc = subprocess.Popen([exe, "-c", str(conf)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            break
        except OSError:
            if proc.poll() is not None:
                pytest.fail(f"mosquitto exited: {proc.stdout.read().decode(errors='replace')}")
            time.sleep(0.05)
    else:
        proc.kill()
        pytest.fail("mosquitto did not listen within 10 s")
    yield port
    proc.terminate()
    try:
        proc.wait(5)
    except subprocess.TimeoutExpired:
        proc.kill()


def test_warnings_over_mqtt(mosquitto):
    import paho.mqtt.client as mqtt

    from ergocap.live.alerts import MqttSink

    got: list[dict] = []
    sub = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="test-sub")
    subscribed = []
    sub.on_message = lambda c, u, m: got.append({"topic": m.topic, **json.loads(m.payload)})
    sub.on_subscribe = lambda *a: subscribed.append(1)
    sub.on_connect = lambda c, u, f, rc, p=None: c.subscribe("ergocap/+/alerts", qos=1)
    sub.connect("127.0.0.1", mosquitto)
    sub.loop_start()
    sink = MqttSink("127.0.0.1", mosquitto)
    try:
        t_end = time.monotonic() + 10
        while not subscribed and time.monotonic() < t_end:
            time.sleep(0.02)
        pl = _pipeline()
        eng = AlertEngine(rules_from_dicts([{"id": "arm_up", "kind": "posture", "angle": "right_shoulder_flexion",
                                             "above_deg": 60, "for_s": 0.1, "severity": "danger"}]), [sink])
        eng.evaluate(pl.worker("w1"), _frames(pl, [0] * 5 + [80] * 20 + [0] * 2))
        while len(got) < 2 and time.monotonic() < t_end:
            time.sleep(0.02)
    finally:
        sink.close()
        sub.loop_stop()
        sub.disconnect()
    assert [(g["topic"], g["rule"], g["state"]) for g in got] == [("ergocap/w1/alerts", "arm_up", "raised"),
                                                                   ("ergocap/w1/alerts", "arm_up", "cleared")]
    assert got[0]["severity"] == "danger" and got[0]["value"] > 60


def test_warnings_as_lsl_markers():
    pylsl = pytest.importorskip("pylsl")
    from ergocap.live.alerts import LslMarkerSink

    name = f"ergocap_alerts_test_{time.monotonic_ns()}"
    sink = LslMarkerSink(name, source_id=name)
    streams = pylsl.resolve_byprop("name", name, 1, 10.0)
    assert streams, "the marker stream was not found on loopback"
    inlet = pylsl.StreamInlet(streams[0])
    inlet.open_stream(10.0)
    pl = _pipeline()
    eng = AlertEngine(rules_from_dicts([{"id": "arm_up", "kind": "posture", "angle": "right_shoulder_flexion",
                                         "above_deg": 60}]), [sink])
    time.sleep(0.3)  # let the inlet's connection settle: markers pushed before it are not buffered for it
    eng.evaluate(pl.worker("w1"), _frames(pl, [80, 80, 0]))
    got = []
    t_end = time.monotonic() + 10
    while len(got) < 2 and time.monotonic() < t_end:
        s, ts = inlet.pull_sample(timeout=0.5)
        if s:
            got.append(json.loads(s[0]))
    assert [(g["rule"], g["state"]) for g in got] == [("arm_up", "raised"), ("arm_up", "cleared")]
    assert inlet.info().type() == "Markers"
    del inlet, sink


def test_score_rule_below_watches_running_ocra_multipliers():
    pl = _pipeline()
    eng = AlertEngine(rules_from_dicts([{"id": "pom", "kind": "score", "score": "ocra_pom:right", "below": 0.7,
                                         "clear": 0.8}]))
    w = pl.worker("w1")
    fs = _frames(pl, [0, 0, 0, 0])
    got = []
    for f, pom in zip(fs, (1.0, 0.6, 0.75, 0.85)):
        w.scores_running["ocra_pom:right"] = pom
        got += eng.evaluate(w, [f])
    assert [(a.state, a.value) for a in got] == [("raised", 0.6), ("cleared", 0.85)]
    assert "below 0.7" in eng.rules[0].describe()
    with pytest.raises(ValueError, match="not both"):
        rules_from_dicts([{"kind": "score", "score": "x", "above": 1, "below": 2}])
