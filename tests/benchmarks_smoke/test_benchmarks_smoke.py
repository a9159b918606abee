"""Smoke tests of benchmarks/: tiny runs of every script, the generator and the helpers.

The OpenSense peer is never run here (it takes ~30 s); its absence must degrade to
null fields. Tests that need ../shared/data are marked ``shared_data`` and skipped when
the data is not there.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCH))

import _common  # noqa: E402
from _synthetic import SyntheticSuit  # noqa: E402

from ergocap.rotations import angle, conjugate, multiply  # noqa: E402

needs_walking = pytest.mark.skipif(not _common.WALKING.exists(), reason=f"{_common.WALKING} not found")


def _last_json(capsys) -> dict:
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("{")]
    assert len(lines) == 1, "a benchmark prints exactly one JSON line"
    return json.loads(lines[0])


def test_synthetic_is_deterministic_unit_and_starts_in_npose():
    a, b = SyntheticSuit(seed=3, noise_deg=0.0), SyntheticSuit(seed=3, noise_deg=0.0)
    ra, rb = a.recording(0.0, 300), b.recording(0.0, 300)
    np.testing.assert_array_equal(ra.quat, rb.quat)
    np.testing.assert_allclose(np.linalg.norm(ra.quat, axis=-1), 1.0, atol=1e-12)
    seg, _ = a.truth(np.array([0.0, 2.0, 4.9]))
    assert np.degrees(angle(seg)).max() < 1e-9  # q_VCS_BCS = identity during the N-pose
    seg, _ = a.truth(np.arange(10.0, 70.0, 0.5))
    assert np.degrees(angle(seg)).max() > 10.0  # and it moves afterwards


def test_synthetic_chunks_are_one_continuous_take():
    sim = SyntheticSuit(seed=1, noise_deg=0.0)
    chunks = list(sim.chunks(7.5, chunk_s=2.0))
    assert [c.n_samples for c in chunks] == [200, 200, 200, 150]
    whole = sim.recording(0.0, 750)
    np.testing.assert_allclose(np.concatenate([c.quat for c in chunks]), whole.quat, atol=1e-12)
    np.testing.assert_allclose(np.concatenate([c.time_s for c in chunks]), whole.time_s, atol=1e-12)


def test_synthetic_suit_forward_axis_is_the_pelvis_bcs_x():
    sim = SyntheticSuit(seed=5, noise_deg=0.0)
    suit = sim.suit()
    j = sim.segments.index("pelvis")
    from ergocap.rotations import rotate

    x_bcs = rotate(sim._p["mount"][j], suit.vcs_forward_axis)  # TRF axis seen in the BCS
    np.testing.assert_allclose(x_bcs, [1.0, 0.0, 0.0], atol=1e-9)


def test_shift_small_runs_and_recovers_truth(capsys):
    import shift_8h

    assert shift_8h.main(["--hours", "0.01", "--chunk-s", "10", "--no-peer"]) == 0
    out = _last_json(capsys)
    assert out["frames"] == out["frames_expected"] == 3600
    assert out["chunks"] == 4
    assert out["frames_per_cpu_s"] > 0 and out["peak_rss_mb"] > 0
    assert out["ratio"] is None and out["peer_skipped"]
    assert out["check_segment_error_deg"]["rms"] < 0.5  # sensor noise is 0.2°


def test_live_step_latency_small(capsys):
    import live_step_latency

    # The service's own tick (MVN datagrams and a replay), a few ticks, no peer.
    assert live_step_latency.main(["--suits", "2", "--modes", "mvn", "replay", "--ticks", "30", "--warmup", "5",
                                   "--repeat", "1"]) == 0
    out = _last_json(capsys)
    assert set(out["summary_ms"]) == {"mvn:2", "replay:1"}
    for case in out["summary_ms"].values():
        ours = case["ours"]
        assert 0 < ours["scores_cpu_p50"] <= ours["tick_cpu_p99"] + 1e-9 and ours["loop_wall_p99"] > 0
        assert ours["frames_short_max"] == 0 and ours["dropped_max"] == 0  # every frame reached the scores


def test_peer_absence_degrades(monkeypatch, tmp_path):
    monkeypatch.setattr(_common, "opensim_available", lambda: False)
    res, reason = _common.run_opensense_peer(tmp_path)
    assert res is None and "opensim" in reason


def test_update_doc_keeps_other_sections(tmp_path):
    import validate_walking as vw

    p = tmp_path / "validation.md"
    p.write_text("# Validation\n\n## Upper limb\n\ntheirs\n")
    vw.update_doc(p, vw.SECTION + "\n\nfirst\n")
    vw.update_doc(p, vw.SECTION + "\n\nsecond\n")
    text = p.read_text()
    assert "## Upper limb\n\ntheirs" in text
    assert text.count(vw.SECTION) == 1 and "second" in text and "first" not in text
    p.write_text(text + "\n## Later section\n\nkept\n")
    vw.update_doc(p, vw.SECTION + "\n\nthird\n")
    text = p.read_text()
    assert "kept" in text and "third" in text and "second" not in text and "theirs" in text


@pytest.mark.shared_data
@needs_walking
def test_read_mot_reference():
    t, cols, in_deg = _common.read_mot(_common.WALKING / "opensense_reference" / "ik_full.mot")
    assert in_deg and len(t) == 2432 and "knee_angle_r" in cols
    assert np.all(cols["knee_angle_r"] >= 0)  # clamped 0..120° in the Rajagopal model


@pytest.mark.shared_data
@needs_walking
def test_kinematics_vs_opensense_without_peer(capsys):
    import kinematics_vs_opensense as kvo

    assert kvo.main(["--repeat", "1", "--no-peer"]) == 0
    out = _last_json(capsys)
    assert out["frames"] == 2432 and out["imus"] == 8
    assert out["ours_frames_per_cpu_s"] > 0
    assert out["opensense_frames_per_cpu_s"] is None and out["ratio"] is None and out["peer_skipped"]


@pytest.mark.shared_data
@needs_walking
def test_validate_walking_floors():
    import validate_walking as vw

    out = vw.compare()
    assert out["frames"] == 2432
    for col, r in out["angles"].items():
        assert r["all"]["r"] > 0.9, col
        assert abs(r["lag_samples"]) <= 1, col
    assert out["all_floors_met"], out["floors"]
