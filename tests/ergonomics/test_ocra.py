"""OCRA index: golden values (ergonomics_tables.md §7, thesis 3.3.1, 3.3.3, 3.4.4), stages, bad input."""

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from ergocap.errors import ConfigError
from typer.testing import CliRunner

from ergocap.cli.main import app
from ergocap.ergonomics.ocra import (ForceExposure, PostureConfig, PostureExposure, compute_ocra, detect_cycles,
                                     duration_multiplier, force_multiplier, force_multiplier_from_borg,
                                     mvc_from_actions, mvc_from_activity, mvc_from_torques, ocra_checklist,
                                     recovery_multiplier, risk_band)
from ergocap.ergonomics.ocra_tables import TABLES, get_tables
from ergocap.ergonomics.task import load_task, task_from_dict
from ergocap.io.recording import InputError

ISSUE_TOML = """\
table_version = "iso11228-3:2007"
[shift]
hours_without_adequate_recovery = 4
[[tasks]]
name = "assembly"
net_duration_min = 440
cycle_time_s = 30
[tasks.right]
technical_actions = 20
force_multiplier = 0.65
posture_multiplier = 0.7
repetitiveness_multiplier = 0.7
additional_multiplier = 1.0
"""


def _task(text: str, name: str = "t.toml"):
    return task_from_dict(tomllib.loads(text), name)


def test_ocra1_vector_cli(tmp_path):
    """§7 OCRA-1: ATA 17 600, RTA 2 522.52, OCRA 6.977, red / red (medium) — through the CLI form of the issue."""
    p = tmp_path / "task.toml"
    p.write_text(ISSUE_TOML)
    r = CliRunner().invoke(app, ["ocra", str(p), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert list(d) == ["right"]
    x = d["right"]
    assert x["ata"] == pytest.approx(17600.0)
    assert x["rta"] == pytest.approx(2522.52)
    assert x["ocra_index"] == pytest.approx(6.977, abs=5e-4)
    assert (x["risk_band"], x["risk_band_5"]) == ("red", "red")
    for k, v in {"duration_multiplier": 1.0, "recovery_multiplier": 0.6, "force_multiplier": 0.65,
                 "posture_multiplier": 0.7, "repetitiveness_multiplier": 0.7, "additional_multiplier": 1.0}.items():
        assert x[k] == pytest.approx(v)


def test_ocra1_from_borg_and_rules():
    """The same vector with FoM from Borg 2, ReM from the cycle-time rule? (CT 30 s > 15 s: needs the share)."""
    t = _task(ISSUE_TOML.replace("force_multiplier = 0.65", "borg = 2")
              .replace("repetitiveness_multiplier = 0.7", "same_actions_share = 0.6"))
    r = compute_ocra(t)["right"]
    assert r.multipliers["force_multiplier"] == pytest.approx(0.65)
    assert r.multipliers["repetitiveness_multiplier"] == pytest.approx(0.7)
    assert r.ocra_index == pytest.approx(6.977, abs=5e-4)


def test_thesis_table13_frequencies():
    """Thesis Table 13: 9 (left) and 13 (right) actions in a 40 s cycle → 13.5 and 19.5 actions/min."""
    t = _task("""[shift]\nhours_without_adequate_recovery = 0\n[[tasks]]\nname = "drilling"
net_duration_min = 60\ncycle_time_s = 40
[tasks.left]\ntechnical_actions = 9\nforce_multiplier = 1\nposture_multiplier = 1
[tasks.right]\ntechnical_actions = 13\nforce_multiplier = 1\nposture_multiplier = 1\n""")
    r = compute_ocra(t)
    assert r["left"].multipliers["frequency_per_min"] == pytest.approx(13.5)
    assert r["right"].multipliers["frequency_per_min"] == pytest.approx(19.5)


def test_thesis_333_force():
    """3.3.3: activity 0.45 for 50 % of the cycle → %MVC 22.5 (Eq. 10) → FoM 0.65 (thesis); < 3 % → 1."""
    mvc = mvc_from_actions([20.0], [0.45], 40.0)
    assert mvc == pytest.approx(22.5)
    assert force_multiplier(mvc, interpolation="column") == pytest.approx(0.65)   # the thesis's reading
    assert force_multiplier(mvc, interpolation="linear") == pytest.approx(0.575)  # the table's note: not the thesis
    assert force_multiplier(2.9) == 1.0


def test_thesis_344_force():
    """3.4.4: FoM 0.6368 is Table 12 linearly interpolated at 20.44 %MVC; the AMS 11.79 %MVC gives 0.8142, not 0.5861."""
    assert force_multiplier(20.44) == pytest.approx(0.6368, abs=1e-9)
    assert force_multiplier(11.79) == pytest.approx(0.8142, abs=1e-9)


def test_force_table_and_borg():
    assert [force_multiplier(x) for x in (5, 10, 20, 30, 40, 50, 80)] == [1.0, 0.85, 0.65, 0.35, 0.2, 0.01, 0.01]
    assert force_multiplier_from_borg(2) == pytest.approx(0.65)
    assert force_multiplier_from_borg(3.5) == pytest.approx(0.275)
    with pytest.raises(ValueError):
        force_multiplier_from_borg(11)


def test_bands_recovery_duration():
    b3, b5 = get_tables().risk_bands_3.value, get_tables().risk_bands_5.value
    assert [risk_band(x, b3) for x in (1.0, 2.2, 2.25, 3.5, 3.6, 20)] == ["green", "green", "yellow", "yellow", "red", "red"]
    assert [risk_band(x, b5) for x in (2.0, 3.0, 4.0, 6.977, 9.5)] == ["green", "yellow", "light_red", "red", "purple"]
    tb = get_tables()
    assert [recovery_multiplier(tb, h) for h in range(9)] == [1.0, 0.9, 0.8, 0.7, 0.6, 0.45, 0.25, 0.1, 0.0]
    assert [duration_multiplier(tb, m) for m in (60, 120, 239, 240, 480, 481)] == [2.0, 1.5, 1.5, 1.0, 1.0, 0.5]
    up = get_tables("ocra-updated:2008")
    assert [duration_multiplier(up, m) for m in (50, 440, 480, 700, 800)] == [2.0, 1.0, 0.95, 0.8, 0.75]
    for v in TABLES.values():  # every table names its source and confidence
        for f in ("kf", "force", "posture_movements", "posture_schedules", "repetitiveness", "additional",
                  "recovery", "duration", "risk_bands_3", "risk_bands_5", "checklist"):
            tag = getattr(v, f)
            assert tag.source and tag.confidence in ("A", "A-", "B", "C")


def _names():
    return ("right_shoulder_flexion", "right_shoulder_abduction", "right_elbow_flexion", "right_elbow_pronation",
            "right_wrist_flexion", "right_wrist_deviation")


def _posture(angles_deg, **kw):
    pe = PostureExposure(PostureConfig("right", _names(), **kw))
    pe.update(np.radians(angles_deg))
    return pe


def test_posture_schedules():
    n = 1000
    a = np.zeros((n, 6))
    a[:300, 1] = 60.0  # abduction >= 45° for 30 % → 0.7 (first schedule)
    a[:300, 5] = 30.0  # ulnar deviation 30 % → 1.0 (second schedule: from 51 %)
    a[:, 2] = 80.0     # elbow still: no movement
    r = _posture(a).result()
    assert r.shares["shoulder"]["abduction_ge_45_deg"] == pytest.approx(0.3)
    assert r.joint_multipliers == {"shoulder": 0.7, "elbow": 1.0, "wrist": 1.0, "hand": None}
    assert r.multiplier == 0.7 and "abduction" in r.driver
    a[:600, 5] = 30.0
    assert _posture(a).result().joint_multipliers["wrist"] == 0.7
    # The updated version has one schedule: 60 % of deviation → 0.6.
    assert _posture(a, tables=get_tables("ocra-updated:2008")).result().joint_multipliers["wrist"] == 0.6
    # Grips from the task file enter the hand joint.
    assert _posture(a).result({"pinch": 0.9}).joint_multipliers["hand"] == 0.6


def test_elbow_movements_and_step_equals_batch():
    t = np.arange(0, 20, 0.01)
    rng = np.random.default_rng(0)
    a = np.zeros((t.size, 6))
    a[:, 2] = 50 + 45 * np.sin(2 * np.pi * t / 4) + rng.normal(0, 1.0, t.size)  # 90° movements with noise
    r = _posture(a).result()
    # the first second starts mid-range (a 45° half-movement): not counted
    assert r.shares["elbow"]["flexion_extension_movement_ge_60_deg"] > 0.88
    assert r.joint_multipliers["elbow"] == 0.6
    small = a.copy()
    small[:, 2] = 50 + 20 * np.sin(2 * np.pi * t / 4) + rng.normal(0, 1.0, t.size)  # 40° movements
    assert _posture(small).result().shares["elbow"]["flexion_extension_movement_ge_60_deg"] == 0.0
    # half the time moving widely, half small: about half
    mixed = a.copy()
    mixed[t.size // 2:, 2] = small[t.size // 2:, 2]
    sh = _posture(mixed).result().shares["elbow"]["flexion_extension_movement_ge_60_deg"]
    assert 0.4 < sh < 0.6
    # the live step, chunks and the batch agree exactly
    batch = _posture(mixed).result().shares
    live = PostureExposure(PostureConfig("right", _names()))
    for f in np.radians(mixed[:600]):
        live.step(f)
    for a0 in range(600, t.size, 137):
        live.update(np.radians(mixed[a0:a0 + 137]))
    assert live.result().shares == batch


def test_posture_gaps_are_excluded_and_reported():
    a = np.zeros((1000, 6))
    a[:400, 1] = 60.0
    a[900:, 1] = np.nan  # 10 % gap
    r = _posture(a).result()
    assert r.shares["shoulder"]["abduction_ge_45_deg"] == pytest.approx(400 / 900)
    assert r.gap_share["right_shoulder_abduction"] == pytest.approx(0.1)


def test_force_stage_torques_and_peak_rule():
    """Eq. 11 with a stand-in loads result: constant 20 % of the limit → 0.65; > 50 % for 15 % → 0.01."""
    names = ["right_shoulder_x_Nm", "right_elbow_y_Nm", "left_elbow_y_Nm"]
    limits = {"right_shoulder_x": 18.0, "right_elbow_y": -22.0, "left_elbow_y": 22.0}
    n = 1000
    tau = np.zeros((n, 3))
    tau[:, 1] = -0.2 * 22.0
    tau[:, 0] = 0.1 * 18.0
    m, used = mvc_from_torques(tau, names, limits, "right")
    assert used == names[:2] and np.allclose(m, 20.0)   # the worst axis per frame
    fe = ForceExposure()
    for k in range(0, n, 100):
        fe.update(m[k:k + 100])
    assert fe.multiplier()[0] == pytest.approx(0.65)
    m2 = m.copy()
    m2[:150] = 60.0
    fe2 = ForceExposure()
    fe2.update(m2)
    fom, how = fe2.multiplier()
    assert fom == 0.01 and "peak" in how
    assert np.allclose(mvc_from_activity([[0.1, 0.3], [np.nan, 0.2]]), [30.0, 20.0])


def test_measured_posture_and_force_enter_the_index():
    t = _task(ISSUE_TOML.replace("force_multiplier = 0.65\n", "").replace("posture_multiplier = 0.7\n", ""))
    a = np.zeros((1000, 6))
    a[:300, 1] = 60.0
    pr = _posture(a).result()
    r = compute_ocra(t, {"right": pr}, {"right": (0.65, "mean 20 %MVC")})["right"]
    assert r.multipliers["posture_multiplier"] == 0.7
    assert r.ocra_index == pytest.approx(6.977, abs=5e-4)
    assert r.sources["posture_multiplier"].startswith("recording")
    with pytest.raises(ValueError, match="no posture information"):
        compute_ocra(t, None, {"right": (0.65, "x")})


def test_checklist_scores_of_the_issue_task():
    """Worked by hand from the §1.9 tables: 20 actions / 30 s = 40/min → frequency item 3
    (anchors 30/min → 1, 40/min → 3); Borg 2 → no force item; no measured posture, CT 30 s →
    no stereotypy; 4 h without recovery → ×1.33; 440 min → ×1.0. Score 3 × 1.33 = 3.99, green
    (≤ 7.5). Borg 3 (moderate force through the cycle) adds 8: (3 + 8) × 1.33 = 14.63, red
    (14.1-22.5)."""
    c = ocra_checklist(_task(ISSUE_TOML.replace("force_multiplier = 0.65", "borg = 2")))["right"]
    assert c["items"]["frequency"] == pytest.approx(3.0)
    assert c["items"]["force"] == 0.0 and c["items"]["posture"] == 0.0
    assert c["items"]["recovery_multiplier"] == pytest.approx(1.33)
    assert c["score"] == pytest.approx(3.99) and c["band"] == "green"
    c3 = ocra_checklist(_task(ISSUE_TOML.replace("force_multiplier = 0.65", "borg = 3")))["right"]
    assert c3["items"]["force"] == 8.0
    assert c3["score"] == pytest.approx(14.63) and c3["band"] == "red"


def test_detect_cycles():
    t = np.arange(0, 60, 0.01)
    x = np.stack([np.sin(2 * np.pi * t / 6.0) + 0.3 * np.sin(2 * np.pi * t / 2.0), np.cos(2 * np.pi * t / 6.0)], 1)
    c = detect_cycles(t, x)
    assert c["period_s"] == pytest.approx(6.0, abs=0.05) and c["n_cycles"] == 10
    assert detect_cycles(t, np.random.default_rng(1).normal(size=(t.size, 2)))["period_s"] is None


@pytest.mark.parametrize("edit, match", [
    (("cycle_time_s = 30", "cycle_time_s = 30\ncolour = 1"), r"\[\[tasks\]\] #1 \(assembly\): unknown key 'colour'"),
    (("force_multiplier", "forse_multiplier"), r"tasks.*right: unknown key 'forse_multiplier'"),
    (("net_duration_min = 440", "net_duration_min = -5"), r"net_duration_min: must be > 0, got -5"),
    (("technical_actions = 20", "technical_actions = 500"), r"technical_actions: 500 actions do not fit a 30 s cycle"),
    (("technical_actions = 20", "technical_actions = 2.5"), r"technical_actions: expected a whole number"),
    (("hours_without_adequate_recovery = 4", "hours_without_adequate_recovery = 9"), r"must be <= 8"),
    (("hours_without_adequate_recovery = 4", ""), r"give hours_without_adequate_recovery"),
    (("iso11228-3:2007", "iso1999"), r"table_version: unknown 'iso1999'"),
    (("posture_multiplier = 0.7", "posture_multiplier = 1.7"), r"posture_multiplier: must be <= 1"),
    (("[shift]", "[shift]\nduration_min = 300"), r"more than \[shift\] duration_min"),
])
def test_bad_task_files(tmp_path, edit, match):
    p = tmp_path / "bad.toml"
    p.write_text(ISSUE_TOML.replace(*edit))
    with pytest.raises(ConfigError, match=match) as e:
        load_task(p)
    assert str(p) in str(e.value)
    r = CliRunner().invoke(app, ["ocra", str(p), "--json"])
    assert r.exit_code == 3 and "error" in r.output  # ConfigError: a task file is configuration


def test_no_force_information_is_an_error(tmp_path):
    p = tmp_path / "t.toml"
    p.write_text(ISSUE_TOML.replace("force_multiplier = 0.65\n", ""))
    r = CliRunner().invoke(app, ["ocra", str(p), "--json"])
    assert r.exit_code == 3 and "no force information" in r.output  # ConfigError: the task file lacks it


def test_infinite_index_when_no_recovery_at_all():
    r = compute_ocra(_task(ISSUE_TOML.replace("= 4", "= 8")))["right"]
    assert r.ocra_index == float("inf") and r.risk_band == "red" and r.notes


def test_elbow_movement_share_survives_random_packet_loss():
    """10 % random single-frame loss must not end every elbow swing (short gaps are bridged)."""
    from ergocap.ergonomics.ocra import PostureConfig, PostureExposure

    names = ("right_elbow_flexion",)
    t = np.arange(6000) / 120.0
    elbow = np.radians(50 + 45 * np.sin(2 * np.pi * 0.4 * t))[:, None]  # 90° swings, 2.5 s period
    clean = PostureExposure(PostureConfig("right", names))
    clean.update(elbow)
    lossy = elbow.copy()
    lossy[np.random.default_rng(0).random(len(t)) < 0.1] = np.nan
    pe = PostureExposure(PostureConfig("right", names))
    for a in range(0, len(t), 120):  # in 1 s chunks, as the live service feeds it
        pe.update(lossy[a:a + 120])
    mv = "flexion_extension_movement_ge_60_deg"
    share_clean = clean.result().shares["elbow"][mv]
    assert share_clean > 0.9
    assert pe.result().shares["elbow"][mv] == pytest.approx(share_clean, abs=0.02)
    # A long gap (0.5 s) still ends the movement in progress.
    gapped = elbow.copy()
    gapped[150:210] = np.nan
    pe2 = PostureExposure(PostureConfig("right", names))
    pe2.update(gapped)
    assert pe2._zz[[k for k in pe2._zz][0]]["vcount"] == np.isfinite(gapped[:, 0]).sum()
