"""%MVC per joint from muscle activity and the OCRA force multiplier (thesis 3.2.2, 3.3.3)."""

import numpy as np
import pytest

from ergocap.muscles.activity import MuscleActivity
from ergocap.muscles.force_multiplier import force_from_activity


def _activity(acts: dict[str, np.ndarray], joints: dict[str, tuple[str, ...]], n: int) -> MuscleActivity:
    names = tuple(acts)
    a = np.stack([acts[k] for k in names], axis=1)
    return MuscleActivity(np.arange(n) / 100.0, names, a, ("c",), np.zeros((n, 1)), np.zeros((n, 1)), np.zeros(n),
                          joints, "test model")


def test_thesis_drilling_value():
    """Supraspinatus 0.45 while drilling (half the cycle), the others under 0.05: 22.5 %MVC → FoM 0.65."""
    n = 1000
    drill = np.arange(n) < n // 2
    acts = {"SUPSP": np.where(drill, 0.45, 0.0), "DELT1": np.where(drill, 0.03, 0.001), "BRA": np.where(drill, 0.04, 0.01)}
    joints = {"SUPSP": ("shoulder",), "DELT1": ("shoulder",), "BRA": ("elbow",)}
    f = force_from_activity(_activity(acts, joints, n), interpolation="column")
    assert f.joint == "shoulder" and f.drivers[0]["muscle"] == "SUPSP"
    assert f.joint_mvc_pct["shoulder"] == pytest.approx(22.5 + 0.05, abs=1e-9)  # its most active muscle at each frame
    assert f.joint_mvc_pct["elbow"] == pytest.approx(2.5, abs=1e-9)
    assert f.multiplier == 0.65
    assert f.drivers[0]["share_most_active"] == pytest.approx(0.5)
    # Table 12 interpolated between its columns instead (20 % → 0.65, 30 % → 0.35)
    lin = force_from_activity(_activity(acts, joints, n), interpolation="linear")
    assert lin.multiplier == pytest.approx(0.65 - 0.3 * (22.55 - 20) / 10)  # 22.5 %MVC alone: 0.575
    # the cobot case: everything under 3 %MVC → 1
    low = force_from_activity(_activity({k: np.minimum(v, 0.025) for k, v in acts.items()}, joints, n))
    assert low.multiplier == 1.0


def test_a_two_joint_muscle_counts_for_both_and_the_worst_joint_drives():
    n = 200
    acts = {"BIClong": np.full(n, 0.3), "DELT2": np.full(n, 0.1), "FCR": np.full(n, 0.05)}
    joints = {"BIClong": ("shoulder", "elbow"), "DELT2": ("shoulder",), "FCR": ("wrist",)}
    act = _activity(acts, joints, n)
    ja = act.joint_activity()
    np.testing.assert_allclose(ja["shoulder"], 0.3)
    np.testing.assert_allclose(ja["elbow"], 0.3)
    f = force_from_activity(act)
    assert f.joint_mvc_pct == pytest.approx({"shoulder": 30.0, "elbow": 30.0, "wrist": 5.0})
    mvc = act.mvc_pct()
    assert mvc["muscles"] == pytest.approx({"BIClong": 30.0, "DELT2": 10.0, "FCR": 5.0})
    assert mvc["joints"] == pytest.approx({"shoulder": 30.0, "elbow": 30.0, "wrist": 5.0})
    assert f.multiplier == pytest.approx(0.35) and f.joint in ("shoulder", "elbow")


def test_peak_rule_and_gaps():
    n = 100
    a = np.full(n, 0.6)
    a[:5] = np.nan
    f = force_from_activity(_activity({"X": a}, {"X": ("shoulder",)}, n))
    assert f.multiplier == 0.01 and "peak rule" in f.how
    with pytest.raises(ValueError, match="all gaps"):
        force_from_activity(_activity({"X": np.full(n, np.nan)}, {"X": ("shoulder",)}, n))
