"""``ergocap cobot nullspace``: the JSON contract and its errors; the live feed behind ``cobot run``."""

from __future__ import annotations

import json
import time

import numpy as np
from typer.testing import CliRunner

from ergocap.cli.main import app
from ergocap.robot import HumanBuffer, Registration, null_space_command, NullSpaceParams

from .conftest import random_states

KEYS = {"distance_m", "gain", "grad_w_q", "tau_nullspace_Nm", "robot_point_m", "human_point_m", "robot_segment",
        "human_segment"}
NAMES = ("right_shoulder", "right_elbow", "right_wrist", "right_hand")


def test_nullspace_json_contract(panda, tmp_path):
    pairs = random_states(panda, 4, seed=21)
    states = [{"q": q.tolist(), "human_rcs_m": dict(zip(NAMES, a.tolist()))} for q, a in pairs]
    states[2]["params"] = {"h": 2, "s": 20, "w_mid": 0.5}
    p = tmp_path / "states.json"
    p.write_text(json.dumps(states))
    res = CliRunner().invoke(app, ["cobot", "nullspace", str(p), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert len(out) == 4 and all(set(o) == KEYS for o in out)
    for (q, a), o, st in zip(pairs, out, states):
        ref = null_space_command(panda, q, a, NullSpaceParams.from_dict(st.get("params")))
        assert o["distance_m"] == ref.distance_m
        np.testing.assert_allclose(o["tau_nullspace_Nm"], ref.tau_nullspace_Nm, atol=1e-12)
        assert len(o["grad_w_q"]) == 7 and len(o["robot_point_m"]) == 3
        assert o["robot_segment"] in ("joint2-joint4", "joint4-joint6")
        assert o["human_segment"] in ("shoulder-elbow", "elbow-wrist", "wrist-hand")


def test_nullspace_errors_name_the_entry(tmp_path):
    p = tmp_path / "bad.json"
    cases = [
        ([{"q": [0] * 6, "human_rcs_m": {}}], "states file .*\\[0\\]\\.q: expected a list of 7"),
        ([{"q": [0] * 7, "human_rcs_m": {"right_shoulder": [0, 0, 0]}}], "missing"),
        ([{"q": [0] * 7, "human_rcs_m": dict.fromkeys(NAMES, [0, 0, 0]), "params": {"h": "x"}}], "h"),
        ({"q": []}, "expected a JSON list"),
    ]
    import re

    for doc, msg in cases:
        p.write_text(json.dumps(doc))
        res = CliRunner().invoke(app, ["cobot", "nullspace", str(p), "--json"])
        assert res.exit_code == 2, res.output
        assert re.search(msg, res.output.replace("\n", "")), res.output
    res = CliRunner().invoke(app, ["cobot", "nullspace", str(tmp_path / "missing.json")])
    assert res.exit_code == 2 and "does not exist" in res.output


def test_live_feed_delivers_suit_frames(tmp_path):
    """The live service of `ergocap serve` (a simulated 17-IMU suit) feeding the controller's buffer."""
    from ergocap.body.model import FULL_SUIT
    from ergocap.calibration.artifact import BodyCalibration, SegmentCalibration
    from ergocap.live.sources.sim import SimSuit
    from ergocap.robot.feeds import LiveFeed

    sim = SimSuit.build(100.0, 7)
    suit = tmp_path / "suit.toml"
    suit.write_text('name = "sim"\necs = "ENU"\n[vcs]\nsegment = "pelvis"\n[segments]\n'
                    + "".join(f'{s} = "{s}"\n' for s in FULL_SUIT))
    # The simulated suit's true mounting and heading (its VCS is its subject's frame, heading 30°).
    from ergocap.rotations import from_axis_angle

    cal = BodyCalibration(from_axis_angle([0, 0, 1], np.radians(30.0)),
                          {s: SegmentCalibration(sim.q_TRF_BCS[i], "truth") for i, s in enumerate(sim.sensors)})
    cal.save(tmp_path / "cal.json")
    buf = HumanBuffer()
    feed = LiveFeed(suit, tmp_path / "cal.json", "sim:1", buf, Registration().guide)
    feed.start()
    try:
        t0 = time.monotonic()
        while buf.pushed < 20 and time.monotonic() - t0 < 20:
            time.sleep(0.05)
    finally:
        feed.stop()
    assert feed.error is None and buf.pushed >= 20
    s = buf.newest
    assert np.isfinite(s.points_VCS).all()
    arm = s.points_VCS[:4]
    L = np.linalg.norm(np.diff(arm, axis=0), axis=1)
    assert np.all((L > 0.1) & (L < 0.5))  # upper arm, forearm, hand of a 1.75 m body
