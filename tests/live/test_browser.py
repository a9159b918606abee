"""The dashboard in a real browser: Debian's headless Chromium driven by playwright-core.

The service replays the bundled drinking trial; the page must load (from the service
alone), the skeleton must move with the data, and a warning must appear. Screenshots
go to ``$ERGOCAP_SCREENSHOTS`` (default: the test's tmp folder).
"""

from __future__ import annotations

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


@pytest.fixture
def server(tmp_path):
    uvicorn = pytest.importorskip("uvicorn")
    from ergocap.body.model import build_body_model
    from ergocap.calibration import calibrate
    from ergocap.io import load_suit, read_trial
    from ergocap.service import ServiceSettings, create_app

    suit = load_suit(EX / "suit.toml")
    rd = lambda n: read_trial(EX / "trials" / n, format="movella_dot")  # noqa: E731
    cal = calibrate(suit, {"npose": rd("01_N_cali").window(0, 1)}, {"elbow_flexion": rd("02_eFlexCali")},
                    body=build_body_model(list(suit.segments), 1.75))
    cal.save(tmp_path / "cal.json")
    rules = tmp_path / "rules.toml"
    rules.write_text('[[rule]]\nid = "reach_forward"\nkind = "posture"\nangle = "right_shoulder_flexion"\n'
                     'above_deg = 40\nfor_s = 0.3\nseverity = "danger"\nmessage = "Arm raised forward: lower the arm"\n')
    settings = ServiceSettings(suit=EX / "suit.toml", calibration=tmp_path / "cal.json",
                               source=f"replay:{EX / 'trials' / '18_drinking'}@2?loop=1", token=TOKEN, rules=rules,
                               port=_free_port())
    app = create_app(settings)
    srv = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=settings.port, log_level="warning"))
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    t_end = time.monotonic() + 15
    while not srv.started and time.monotonic() < t_end:
        time.sleep(0.05)
    assert srv.started, "uvicorn did not start"
    yield f"http://127.0.0.1:{settings.port}"
    srv.should_exit = True
    th.join(10)


def test_dashboard_in_headless_chromium(server, tmp_path):
    exe = _chromium()
    if exe is None:
        pytest.skip("chromium not found (apt-get install -y chromium; tests/live/setup_ci.sh)")
    if shutil.which("node") is None:
        pytest.skip("node not found (apt-get install -y nodejs npm; tests/live/setup_ci.sh)")
    if not (BROWSER / "node_modules" / "playwright-core").is_dir():
        pytest.skip("playwright-core not installed: run `npm ci` in tests/live/browser (tests/live/setup_ci.sh)")
    shots = Path(os.environ.get("ERGOCAP_SCREENSHOTS", tmp_path / "shots"))
    r = subprocess.run(["node", str(BROWSER / "check.mjs"), f"{server}/dashboard/?token={TOKEN}", str(shots), exe],
                       capture_output=True, text=True, timeout=75, cwd=BROWSER)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["ok"], res["errors"]
    assert res["status"] == 200 and res["title"] == "ergocap live"
    assert res["errors"] == [], res["errors"]  # no script error, no failed request
    assert all(u.startswith(server) for u in res["requests"]), res["requests"]  # nothing from the network
    assert res["workers"] == ["18_drinking"]
    assert res["skeleton_moved_m"] > 0.01 and res["canvas_changed"] and res["updates"] >= 5
    assert "reach_forward" in res["alert_text"] and "lower the arm" in res["alert_text"]
    # One gauge per zoned angle the suit computes: the OCRA postures of the right arm
    # (shoulder flexion, abduction; forearm pronation; wrist flexion, deviation) and the elbow's REBA classes.
    assert res["gauges"] == 6
    assert (shots / "dashboard_1.png").stat().st_size > 10_000
    assert (shots / "dashboard_alert.png").stat().st_size > 10_000
