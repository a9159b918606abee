"""EN 1005-3: Table 9 (F_B from the log-normal), multipliers and zones, Table 14 and the torque limits."""

from __future__ import annotations

import numpy as np
import pytest

from ergocap.ergonomics.en1005_3 import (
    ACTIVITIES, THESIS_AXES, THESIS_SIGN, THESIS_TABLE14, TABLE14_STATURE_M, assess_force, fb_n, joint_torque_limits,
    m_d, m_f, m_v, risk_zone, table14,
)

# Thesis Table 9 (mean, SD, F_B) — the golden values.
TABLE9 = [
    (278.0, 62.2, 250), (58.0, 18.4, 50), (88.6, 33.2, 75), (65.5, 26.2, 55), (85.6, 24.6, 75), (312.0, 84.4, 275),
    (78.0, 42.7, 62), (246.0, 45.7, 225), (67.9, 33.5, 55), (233.7, 81.0, 200), (164.6, 44.9, 145),
]


@pytest.mark.parametrize("mean, sd, fb", TABLE9)
def test_table9_reproduced_within_half_a_newton(mean, sd, fb):
    assert abs(fb_n(mean, sd) - fb) <= 0.5


def test_activities_are_table9():
    assert [(a.mean_N, a.sd_N, a.fb_table_N) for a in ACTIVITIES] == [(m, s, float(f)) for m, s, f in TABLE9]


def test_multipliers_and_zones():
    assert (m_v(False), m_v(True)) == (1.0, 0.8)
    assert [m_f(f, 2.0) for f in (0.1, 0.2, 1.0, 2.0, 10.0, 20.0)] == [1.0, 1.0, 0.8, 0.8, 0.5, 0.5]
    assert [m_f(f, 5.0) for f in (0.1, 1.0, 10.0)] == [0.8, 0.5, 0.3]
    assert [m_d(h) for h in (0.5, 1.0, 1.5, 2.0, 8.0)] == [1.0, 1.0, 0.8, 0.8, 0.5]
    assert [risk_zone(x) for x in (0.5, 0.51, 0.7, 0.71)] == ["green", "yellow", "yellow", "red"]
    a = assess_force(20.0, 50.0, movement=True, frequency_per_min=5, action_time_s=2, duration_h=4)
    assert a.fbr_N == pytest.approx(50 * 0.8 * 0.5 * 0.5) and a.zone == "red"
    with pytest.raises(ValueError, match="above EN 1005-3"):
        m_f(30, 1)
    with pytest.raises(ValueError, match="0-8 h"):
        m_d(9)


def test_table14_at_the_stated_stature():
    """Every printed cell but one (outwards, shoulder rotation: 21 printed, 24 computed) at 1.72 m."""
    t = table14(TABLE14_STATURE_M)
    misses = []
    for act, cells in THESIS_TABLE14.items():
        for col, v in cells.items():
            ours = THESIS_SIGN[col] * t[act][THESIS_AXES[col]]
            if round(ours) != v:
                misses.append((act, col, v, round(ours, 2)))
    assert misses == [("arm_sitting_outwards", "Sy", 21, 24.03)]
    # Cells the thesis leaves blank are zero here, except the elbow's varus-valgus (no DOF).
    blank = {(a, THESIS_AXES[c]) for a, cells in THESIS_TABLE14.items() for c in cells}
    for act, row in t.items():
        for ax, v in row.items():
            if (act, ax) not in blank and ax != "elbow_abduction":
                assert abs(v) < 1e-9, (act, ax, v)


def test_stature_range_reproducing_table14():
    ok = []
    for H in np.arange(1.60, 1.90, 0.0025):
        t = table14(float(H))
        n_bad = sum(round(THESIS_SIGN[c] * t[a][THESIS_AXES[c]]) != v for a, cells in THESIS_TABLE14.items()
                    for c, v in cells.items())
        if n_bad == 1:
            ok.append(float(H))
    assert min(ok) == pytest.approx(1.7125) and max(ok) == pytest.approx(1.755)


def test_joint_torque_limits_keys_and_values():
    lim = joint_torque_limits(1.72)
    assert set(lim) == {f"{s}_{a}_Nm" for s in ("right", "left") for a in (
        "shoulder_flexion", "shoulder_abduction", "shoulder_rotation", "elbow_flexion", "wrist_flexion", "wrist_deviation")}
    assert lim["right_shoulder_flexion_Nm"] == pytest.approx(55 * 0.186 * 1.72)  # pulling, lever = upper arm
    assert lim["right_elbow_flexion_Nm"] == pytest.approx(50 * 0.254 * 1.72)
    th = joint_torque_limits(source="thesis", sides=("right",))
    assert th == {"right_shoulder_abduction_Nm": 18, "right_shoulder_rotation_Nm": 21, "right_shoulder_flexion_Nm": 18,
                  "right_elbow_flexion_Nm": 22, "right_wrist_flexion_Nm": 10, "right_wrist_deviation_Nm": 9}
    assert joint_torque_limits(1.90)["left_wrist_flexion_Nm"] > lim["left_wrist_flexion_Nm"]  # scales with H
