"""The dashboard's cobot view: the JSON payload and the JS that draws it (run under node with a
recording canvas: the least-distance segment is drawn in yellow between the witness points)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from ergocap.robot import CobotConfig, CobotController, HumanBuffer, Registration
from ergocap.robot.dashboard import cobot_view

from .test_controller import Q0, _points, _run

JS = Path(__file__).resolve().parents[2] / "src" / "ergocap" / "service" / "dashboard" / "cobot.js"


@pytest.fixture(scope="module")
def view(panda):
    buf = HumanBuffer()
    ctl = CobotController(panda, Registration(), buf, CobotConfig(gravity=False))
    pts, arm = _points(panda, Q0)
    _run(ctl, buf, Q0, pts, 600)
    return cobot_view(ctl), ctl, arm


def test_payload(view, panda):
    v, ctl, arm = view
    json.dumps(v)  # plain JSON
    assert v["format"] == "ergocap.cobot_view/1" and v["frame"] == "RCS"
    chain = np.array(v["robot_chain"])
    assert chain.shape == (9, 3)
    np.testing.assert_allclose(chain[1:], panda.joint_origins(Q0), atol=1e-12)
    np.testing.assert_allclose(v["arm"], arm, atol=1e-12)
    ld = v["least_distance"]
    assert ld["distance_m"] == pytest.approx(ctl.distance_m)
    assert np.linalg.norm(np.subtract(ld["robot_point"], ld["human_point"])) == pytest.approx(ld["distance_m"])
    assert v["robot_segments"] == [[2, 4], [4, 6]] and not v["tripped"]


def test_payload_without_human_data(panda):
    v = cobot_view(CobotController(panda, Registration(), HumanBuffer()), Q0)
    assert v["least_distance"] is None and v["tripped"] and all(p == [None] * 3 for p in v["arm"])
    json.dumps(v)


def test_cobot_js_draws_robot_arm_and_least_distance(view, tmp_path):
    node = shutil.which("node")
    assert node, "node is needed to run the dashboard's JS (the live browser tests install it)"
    v, _, _ = view
    script = tmp_path / "run.js"
    script.write_text("""
const api = require(%s);
const calls = [];
let style = null, path = [];
const ctx = new Proxy({}, {
  get: (t, k) => k === "moveTo" || k === "lineTo" ? (x, y) => path.push([x, y])
      : k === "beginPath" ? () => { path = []; }
      : k === "stroke" ? () => calls.push({color: t.strokeStyle, path: path.slice()})
      : k in t ? t[k] : () => {},
  set: (t, k, v) => { t[k] = v; return true; },
});
const canvas = {width: 360, height: 300, getContext: () => ctx, parentElement: null};
const v = %s;
api.draw(v, canvas);
const ld = v.least_distance;
console.log(JSON.stringify({calls, expect: [api.project(ld.robot_point, 360, 300), api.project(ld.human_point, 360, 300)]}));
""" % (json.dumps(str(JS)), json.dumps(v)))
    res = subprocess.run([node, str(script)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    colors = [c["color"] for c in out["calls"]]
    assert colors.count("#f2d024") == 1 and "#d23c3c" in colors and "#8a96a3" in colors
    yellow = next(c for c in out["calls"] if c["color"] == "#f2d024")
    np.testing.assert_allclose(yellow["path"], out["expect"], atol=1e-9)
    red = next(c for c in out["calls"] if c["color"] == "#d23c3c")
    assert len(red["path"]) == 4  # shoulder, elbow, wrist, hand
