"""How joint torques become the OCRA force level (docs/ergonomics.md).

The external-wrench part of the Newton-Euler moments is set against the EN 1005-3
joint-torque limits; the arm's own weight is reported apart. Oracles: EN 1005-3 Table 14
itself (F_B at the fingertip of a massless arm in the reference posture is exactly 100 %
of the limit on its axis, computed by ``table14``'s own cross products), the linearity of
Eq. 12 in the wrench, and the issue's floors on the bundled drinking trial with the cup.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ergocap.body.anthropometry import segment_lengths
from ergocap.body.model import build_body_model
from ergocap.ergonomics.en1005_3 import ACTIVITIES, joint_torque_limits, table14
from ergocap.loads import FtPose, HandMount, LoadsConfig, build_loads_model, solve
from ergocap.loads.newton_euler import external_model
from ergocap.loads.wrench import WrenchSeries, read_wrench_csv
from ergocap.rotations import as_matrix, from_axis_angle

EX = Path(__file__).resolve().parents[2] / "examples" / "upperlimb_imu_optical"
T = EX / "trials"
ARM = ["chest", "right_upper_arm", "right_forearm", "right_hand"]


def _reference_posture(h: float):
    """Table 14's posture: upper arm hanging, elbow at 90°, forearm and hand forward; sensor at the fingertip."""
    body = build_body_model(ARM, h)
    L = segment_lengths(h, "drillis_contini")
    mount = HandMount("right", np.array([0.0, 0.0, -L.hand]), np.array([1.0, 0, 0, 0]), 1.0)
    model = build_loads_model(body, LoadsConfig(mass_kg=70.0), FtPose((mount,), 1.0, "test"))
    q = np.tile(np.array([1.0, 0, 0, 0]), (1, len(body.segments), 1))
    fore = from_axis_angle([0.0, -1.0, 0.0], np.pi / 2)
    for s in ("right_forearm", "right_hand"):
        q[0, body.segments.index(s)] = fore
    return body, model, q, as_matrix(fore)


def test_the_external_part_of_fb_at_the_hand_is_table14():
    h = 1.72
    body, model, q, R = _reference_posture(h)
    z = np.zeros((1, len(body.segments), 3))
    t14 = table14(h)
    ext = external_model(model)
    for a in ACTIVITIES:
        if a.key not in t14:
            continue
        F = a.fb_table_N * np.array(a.direction)  # on the hand, VCS
        w = np.concatenate([R.T @ F, np.zeros(3)])[None]  # sensor frame = hand BCS
        tq = solve(ext, q, z, z, z, w)[0][0]
        for name, want in t14[a.key].items():
            assert tq[model.names.index(f"right_{name}_Nm")] == pytest.approx(want, abs=1e-9), (a.key, name)
        # ... so the most loaded axis is at 100 % of its limit or more (the limit is the
        # smallest magnitude over the activities loading that axis).
        lim = joint_torque_limits(h, sides=("right",))
        worst = max(abs(tq[model.names.index(k)]) / v for k, v in lim.items())
        assert worst >= 1.0 - 1e-9


def test_the_two_parts_add_up_and_the_external_part_ignores_the_arm():
    """Eq. 12 is linear in the wrench: total = external + no-wrench moments, for any motion."""
    rng = np.random.default_rng(3)
    body, model, q, _ = _reference_posture(1.75)
    n, k = 50, len(body.segments)
    q = q + 0.3 * rng.normal(size=(n, k, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    w, al, acc = (rng.normal(size=(n, k, 3)) for _ in range(3))
    wr = rng.normal(size=(n, 6)) * [20, 20, 20, 1, 1, 1]
    total = solve(model, q, w, al, acc, wr)[0]
    body_only = solve(model, q, w, al, acc, None)[0]
    external = solve(external_model(model), q, w, al, acc, wr)[0]
    np.testing.assert_allclose(total, body_only + external, atol=1e-9)
    heavy = build_loads_model(build_body_model(ARM, 1.75), LoadsConfig(mass_kg=140.0, inertia_model="deleva_male"),
                              FtPose((model.limbs[0].mount,), 1.0, "t"))
    np.testing.assert_allclose(solve(external_model(heavy), q, w, al, acc, wr)[0], external, atol=1e-12)


def test_a_cup_stays_light_and_heavier_loads_score_worse(drinking):
    """The issue's floors: the 0.3 kg cup keeps FoM >= 0.8 and OCRA <= 1.3x the index without
    the wrench; the same wrench scaled to heavier loads lowers FoM monotonically."""
    p, rec = drinking
    cup = read_wrench_csv(EX / "cup_wrench.csv")
    base = p.assess(rec).ocra["right"]
    res = {}
    for kg in (0.3, 1.0, 2.0, 3.0, 5.0):
        ws = WrenchSeries(cup.time_s, cup.wrench * (kg / 0.3))
        a = p.assess(rec, ws)
        res[kg] = (a.ocra["right"].multipliers["force_multiplier"], a.ocra["right"].ocra_index,
                   a.summary()["torques"]["mean_mvc_pct"]["right"], a)
    fom_cup, idx_cup, mvc_cup, a_cup = res[0.3]
    assert fom_cup >= 0.8
    assert idx_cup <= 1.3 * base.ocra_index
    assert res[5.0][0] < fom_cup
    foms = [res[k][0] for k in sorted(res)]
    mvcs = [res[k][2] for k in sorted(res)]
    assert all(b <= a for a, b in zip(foms, foms[1:])) and foms[0] > foms[-1]
    assert all(b > a for a, b in zip(mvcs, mvcs[1:]))
    # %MVC of the external part is linear in the load (the arm's own weight is not in it)
    assert res[3.0][2] == pytest.approx(10 * mvc_cup, rel=1e-9)
    # both torque parts are reported: the arm's own weight dominates the cup's moment at the shoulder
    ax = a_cup.summary()["torques"]["axes"]["right_shoulder_flexion"]
    assert ax["body"]["peak_abs_Nm"] > 3 * ax["external"]["peak_abs_Nm"] > 0
    assert any("own weight" in n for n in a_cup.notes)


def test_the_thesis_reading_scores_the_cup_as_maximal(drinking):
    """force_from_torques = "total" (thesis 3.4.4, Eq. 11 on the whole moment) is what the issue measured."""
    from dataclasses import replace

    p, rec = drinking
    q = replace(p, task=replace(p.task, force_from_torques="total"))
    a = q.assess(rec, EX / "cup_wrench.csv")
    assert a.ocra["right"].multipliers["force_multiplier"] == pytest.approx(0.01)
