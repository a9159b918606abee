"""The dashboard in a real browser: Debian's headless Chromium driven by playwright-core.

The service replays the bundled drinking trial; the page must load (from the service
alone), the skeleton must move with the data, and a warning must appear. Screenshots
go to ``$ERGOCAP_SCREENSHOTS`` (default: the test's tmp folder).
"""

from __future__ import annotations

from dataclasses import replace

import json
import os
import shutil
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EX = ROOT / "examples" / "upperlimb_imu_optical"
BROWSER = Path(__file__).with_name("browser")
TOKEN = "browser-token-for-the-test"


def _chromium() -> str | None:
    for c in (os.environ.get("CHROMIUM"), shutil.which("chromium"), shutil.which("chromium-browser")):
        if c and Path(c).exists():
            return c
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _serve(settings):
    import uvicorn
    from ergocap.service import create_app

    app = create_app(settings)
    srv = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=settings.port, log_level="warning"))
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    t_end = time.monotonic() + 30
    while not srv.started and time.monotonic() < t_end:
        time.sleep(0.05)
    assert srv.started, "uvicorn did not start"
    return srv, th


@pytest.fixture
def server(tmp_path):
    pytest.importorskip("uvicorn")
    from ergocap.body.model import build_body_model
    from ergocap.calibration import calibrate
    from ergocap.io import load_suit, read_trial
    from ergocap.service import ServiceSettings

    # The engine under test, in the DOTs' own frames: the heading stage's live = batch is
    # tests/pipeline/test_parity.py's.
    suit = replace(load_suit(EX / "suit.toml"), heading={})
    rd = lambda n: read_trial(EX / "trials" / n, format="movella_dot")  # noqa: E731
    cal = calibrate(suit, {"npose": rd("01_N_cali").window(0, 1)}, {"elbow_flexion": rd("02_eFlexCali")},
                    body=build_body_model(list(suit.segments), 1.75))
    cal.save(tmp_path / "cal.json")
    rules = tmp_path / "rules.toml"
    # A posture rule that raises and clears every cycle, and the running index's bands.
    rules.write_text('[[rule]]\nid = "reach_forward"\nkind = "posture"\nangle = "right_shoulder_flexion"\n'
                     'above_deg = 40\nfor_s = 0.3\nseverity = "danger"\nmessage = "Arm raised forward: lower the arm"\n'
                     '[[rule]]\nid = "right_ocra_index"\nkind = "band"\nscore = "ocra_index:right"\n'
                     'bands = [2.2, 3.5]\nnames = ["yellow", "red"]\nmin_time_s = 5\n'
                     'message = "{label}: {band} band ({value:.1f})"\n')
    settings = ServiceSettings(suit=EX / "suit.toml", calibration=tmp_path / "cal.json",
                               source=f"replay:{EX / 'trials' / '18_drinking'}@2?loop=1", token=TOKEN, rules=rules,
                               task=EX / "drinking_task.toml", port=_free_port())
    srv, th = _serve(settings)
    yield f"http://127.0.0.1:{settings.port}"
    srv.should_exit = True
    th.join(10)


def _readme_calibrated_server(tmp_path, take: Path):
    """The example suit with its heading stage, calibrated as the README does, replaying ``take``."""
    pytest.importorskip("uvicorn")
    from ergocap.pipeline import Pipeline
    from ergocap.service import ServiceSettings

    t = EX / "trials"
    p = Pipeline.from_files(EX / "suit.toml")
    p.calibrate({"npose": (t / "01_N_cali", (0.0, 1.0))},
                {"elbow_flexion": t / "02_eFlexCali", "elbow_pronation": t / "03_eProCali",
                 "wrist_flexion": t / "04_wFlexCali", "wrist_deviation": t / "05_wDevCali"},
                heading_trials=[t / "09_sEleCali", t / "10_sProCali"])
    p.calibration.save(tmp_path / "cal.json")
    settings = ServiceSettings(suit=EX / "suit.toml", calibration=tmp_path / "cal.json",
                               source=f"replay:{take}@2?loop=1", token=TOKEN, port=_free_port())
    srv, th = _serve(settings)
    return f"http://127.0.0.1:{settings.port}", srv, th


@pytest.fixture
def heading_server(tmp_path):
    """The wrist-deviation take, where the forearm and hand sensors sit in a disturbed field (the
    hand's heading has no evidence there; the forearm's comes from the elbow constraint)."""
    url, srv, th = _readme_calibrated_server(tmp_path, EX / "trials" / "05_wDevCali")
    yield url
    srv.should_exit = True
    th.join(10)


@pytest.fixture
def gimbal_server(tmp_path, shared_data):
    """The shoulder-abduction take 14 (real data): abduction to 80-90°, the ZXY shoulder's lock."""
    url, srv, th = _readme_calibrated_server(
        tmp_path, shared_data / "upperlimb_imu_optical" / "trials" / "14_shoulderAbduction")
    yield url
    srv.should_exit = True
    th.join(10)


@pytest.fixture
def grid_server(tmp_path):
    """Three simulated 17-IMU suits with their true sensor mounting: three panels, both arms, trunk and neck."""
    pytest.importorskip("uvicorn")
    import numpy as np

    from ergocap.body.model import FULL_SUIT
    from ergocap.calibration.artifact import BodyCalibration, SegmentCalibration
    from ergocap.live.sources.sim import SimSuit
    from ergocap.rotations import from_axis_angle
    from ergocap.service import ServiceSettings

    sim = SimSuit.build(100.0, 7)
    suit = tmp_path / "suit.toml"
    suit.write_text('name = "sim"\necs = "ENU"\n[vcs]\nsegment = "pelvis"\n[segments]\n'
                    + "".join(f'{s} = "{s}"\n' for s in FULL_SUIT))
    cal = BodyCalibration(from_axis_angle([0, 0, 1], np.radians(30.0)),
                          {s: SegmentCalibration(sim.q_TRF_BCS[i], "truth") for i, s in enumerate(sim.sensors)})
    cal.save(tmp_path / "cal.json")
    settings = ServiceSettings(suit=suit, calibration=tmp_path / "cal.json", source="sim:3", token=TOKEN,
                               port=_free_port())
    srv, th = _serve(settings)
    yield f"http://127.0.0.1:{settings.port}"
    srv.should_exit = True
    th.join(10)


def _browser_ready() -> str:
    exe = _chromium()
    if exe is None:
        pytest.skip("chromium not found (apt-get install -y chromium; tests/live/setup_ci.sh)")
    if shutil.which("node") is None:
        pytest.skip("node not found (apt-get install -y nodejs npm; tests/live/setup_ci.sh)")
    if not (BROWSER / "node_modules" / "playwright-core").is_dir():
        pytest.skip("playwright-core not installed: run `npm ci` in tests/live/browser (tests/live/setup_ci.sh)")
    return exe


def _check(url: str, shots: Path, exe: str, mode: str) -> dict:
    r = subprocess.run(["node", str(BROWSER / "check.mjs"), url, str(shots), exe, mode],
                       capture_output=True, text=True, timeout=150, cwd=BROWSER)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["ok"], res["errors"]
    assert res["status"] == 200 and res["title"] == "ergocap live"
    assert res["errors"] == [], res["errors"]  # no script error, no failed request
    assert all(u.startswith(url.split("/dashboard")[0]) for u in res["requests"]), res["requests"]  # nothing from the network
    return res


def _shots(tmp_path) -> Path:
    return Path(os.environ.get("ERGOCAP_SCREENSHOTS", tmp_path / "shots"))


def test_dashboard_in_headless_chromium(server, tmp_path):
    exe = _browser_ready()
    shots = _shots(tmp_path)
    res = _check(f"{server}/dashboard/?token={TOKEN}", shots, exe, "single")
    assert res["workers"] == ["18_drinking"]
    assert res["skeleton_moved_m"] > 0.01 and res["canvas_changed"] and res["updates"] >= 5
    assert res["trend_changed"]  # the trend scrolls
    # sound: blocked by the browser until a click, and the page says so; a click enables it
    assert res["sound_state_before"] == "blocked" and "click to enable sound" in res["sound_before"]
    assert res["sound_state_after"] == "on" and "sound on" in res["sound_after"]
    assert res["beeps"] >= 1
    # the running OCRA index (the task's, red as batch assess rates it) and the body-region lights
    assert "OCRA index" in res["index_text"] and "red" in res["index_text"]
    lights = dict(res["lights"])
    assert lights["right_elbow"] == "red" and lights["trunk"] == "not measured"
    # labels in words, labelled time-in-zone bars
    assert res["raw_keys"] == [], res["raw_keys"]
    assert any("Right shoulder flexion" in t for t in res["labels"])
    assert res["zone_legends"] and all("%" in t for t in res["zone_legends"])
    # One gauge per zoned angle the suit computes: the OCRA postures of the right arm
    # (shoulder flexion, abduction; forearm pronation; wrist flexion, deviation) and the elbow's REBA classes.
    assert res["gauges"] == 6
    # warnings: one line per episode, shown once, cleared ones marked; the banner follows
    pg = res["page"]
    assert pg["ids"] == pg["unique_ids"] and pg["li"] == pg["episodes"], pg
    assert pg["cleared_li"] >= 1 and "cleared" in pg["first_cleared"]
    assert pg["stale_on_banner"] == [], pg
    assert pg["banner_count"] == pg["active"] and pg["banner_visible"] == (pg["active"] > 0)
    # every raise the service counted reaches the page, and none is shown twice
    r = res["raised"]
    assert r["before"] >= 1 and r["before"] <= r["on_page"] <= r["after"], r
    for name in ("dashboard_1.png", "dashboard_alert.png", "dashboard_cleared.png"):
        assert (shots / name).stat().st_size > 10_000


def test_dashboard_grid_of_workers(grid_server, tmp_path):
    exe = _browser_ready()
    shots = _shots(tmp_path)
    res = _check(f"{grid_server}/dashboard/?token={TOKEN}", shots, exe, "grid")
    assert res["workers"] == ["sim0", "sim1", "sim2"]
    boxes = res["boxes"]
    # one panel per worker, side by side in a grid: none overlaps another, two share a row
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            assert a[0] + a[2] <= b[0] + 1 or b[0] + b[2] <= a[0] + 1 or a[1] + a[3] <= b[1] + 1 or b[1] + b[3] <= a[1] + 1
    assert len({round(b[1]) for b in boxes}) < len(boxes)
    regions = {r for r, light, _ in res["lights"] if light != "not measured"}
    assert {"right_shoulder", "left_shoulder", "trunk", "neck"} <= regions
    assert (shots / "dashboard_grid.png").stat().st_size > 10_000


def test_dashboard_names_the_sensors_the_heading_stage_cannot_correct(heading_server, tmp_path):
    """Issue 9: a take where no heading evidence is trustworthy for a sensor says so on the
    dashboard (the sensor, the span, the reason), as the batch report does."""
    exe = _browser_ready()
    shots = _shots(tmp_path)
    res = _check(f"{heading_server}/dashboard/?token={TOKEN}", shots, exe, "heading")
    texts = res["sensor_warnings"]
    # The hand's field is disturbed and the wrist-deviation movement leaves its joint
    # constraint unexcited: warned. The forearm's field is disturbed too, but the elbow's
    # constraint gives it a heading (the example suit's method): no warning for it.
    assert any(t.startswith("⚠ Right hand:") and "magnetic field strength" in t for t in texts), texts
    assert not any(t.startswith("⚠ Right forearm:") for t in texts), texts
    assert not any("right_" in t.split(":")[0] for t in texts)  # the sensor in words
    assert (shots / "dashboard_heading.png").stat().st_size > 10_000


def test_dashboard_flags_the_shoulder_near_its_gimbal_lock(gimbal_server, tmp_path):
    """Issue 9: near 90° of abduction the shoulder's flexion and rotation are not robust; the
    gauges say so (the flexion gauge shows the elevation the scorers read), the panel too."""
    exe = _browser_ready()
    shots = _shots(tmp_path)
    res = _check(f"{gimbal_server}/dashboard/?token={TOKEN}", shots, exe, "gimbal")
    flagged = {a: (title, val) for a, title, val in res["lock_gauges"]}
    assert "right_shoulder_flexion" in flagged, flagged
    title, val = flagged["right_shoulder_flexion"]
    assert "gimbal lock" in title and "elevation" in title
    assert 75 <= float(val.rstrip("°")) <= 105  # the elevation at ~90° of abduction, not the swinging flexion
    assert any(t.startswith("⚠ Right shoulder:") and "gimbal lock" in t for t in res["sensor_warnings"]), res
    assert (shots / "dashboard_gimbal.png").stat().st_size > 10_000
