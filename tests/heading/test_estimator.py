"""The heading stage on simulated chains with known per-sensor heading offsets (tests/heading/sim.py)."""

from dataclasses import replace

import numpy as np
import pytest

from ergocap.errors import InputError
from ergocap.heading import (
    HeadingConfig,
    HeadingEstimator,
    HeadingFlag as F,
    estimate_headings,
    estimate_headings_offline,
    fit_magnetometer_prior,
)
from ergocap.heading.estimator import _segments_of

from .sim import ARM, heading_error_deg, simulate_chain

OFFSETS = {"right_upper_arm": 30.0, "right_forearm": -45.0, "right_hand": 70.0}
B_UA = np.array([0.10, 0.12, -0.03])  # 16 % of the field, like the bundled upper-arm DOT
CFG = HeadingConfig(method="magnetometer", reference="chest", gate=0.2)


@pytest.fixture(scope="module")
def arm():
    return simulate_chain(seed=1, offsets_deg=OFFSETS)


def _err(res, sim, after_s=3.0):
    e = heading_error_deg(res.recording.quat, sim.q_true)
    return np.abs(e[sim.recording.time_s >= after_s])


def test_offsets_are_recovered_and_flagged(arm):
    res = estimate_headings(arm.recording, arm.suit, CFG)
    e = _err(res, arm)
    assert np.nanmax(e) < 0.5, np.nanmax(e, axis=0)  # every sensor in the chest's frame within 0.5°
    for j, s in enumerate(ARM[1:], start=1):
        assert abs(np.degrees(res.offset_rad[-1, j]) - OFFSETS[s]) < 0.3
    assert np.all(res.flags[:, 0] & F.REFERENCE)
    assert np.all(res.flags[50:, 1:] & F.CORRECTED)
    assert res.recording.source["ecs"] == "common:chest" and res.report.frame == "common:chest"
    # The first sample closes the first epoch: it is corrected from its own reading (causal),
    # within the magnetometer noise, and the estimate settles as readings accrue.
    assert np.all(res.flags[0, 1:] & F.CORRECTED) and np.nanmax(_err(res, arm, after_s=0.0)) < 3.0
    assert res.report.warnings == []
    np.testing.assert_array_equal(res.recording.quat[:, 0], arm.recording.quat[:, 0])


def test_the_hard_iron_offset_is_estimated_where_the_sensor_turns():
    sim = simulate_chain(seed=2, offsets_deg=OFFSETS, hard_iron={"right_upper_arm": B_UA})
    est = _err(estimate_headings(sim.recording, sim.suit, CFG), sim, after_s=20.0)[:, 1]
    fixed = _err(estimate_headings(sim.recording, sim.suit, CFG.with_(hard_iron="prior")), sim, after_s=20.0)[:, 1]
    # The 2 s zero prior shrinks the offset a little: the heading converges as data accrues.
    assert np.nanmax(est) < 2.5 and est[-1] < 1.5, (np.nanmax(est), est[-1])
    assert np.nanmedian(fixed) > 4.0  # left at zero the offset turns the heading (why it is estimated)


def test_split_and_resume_at_random_blocks_equals_one_run(arm):
    rec = arm.recording
    segs = _segments_of(rec, arm.suit)
    one = HeadingEstimator(segs, rec.rate_hz, CFG).update(rec.time_s, rec.quat, rec.mag, rec.gyr)
    rng = np.random.default_rng(7)
    for gyro in (True, False):
        est = HeadingEstimator(segs, rec.rate_hz, CFG)
        cuts = np.sort(rng.choice(np.arange(1, rec.n_samples), size=40, replace=False))
        cuts = np.concatenate([[0, 1, 2, 3], cuts[cuts > 3], [rec.n_samples]])
        parts = [est.update(rec.time_s[a:b], rec.quat[a:b], rec.mag[a:b], rec.gyr[a:b] if gyro else None)
                 for a, b in zip(cuts[:-1], cuts[1:]) if b > a]
        ref = one if gyro else HeadingEstimator(segs, rec.rate_hz, CFG).update(rec.time_s, rec.quat, rec.mag, None)
        q = np.concatenate([p.q for p in parts])
        np.testing.assert_allclose(q, ref.q, rtol=0, atol=1e-12, equal_nan=True)
        np.testing.assert_array_equal(np.concatenate([p.flags for p in parts]), ref.flags)
        np.testing.assert_allclose(np.concatenate([p.offset_rad for p in parts]), ref.offset_rad, rtol=0, atol=1e-12)


def test_split_and_resume_keeps_warnings_and_disturbance_flags():
    sim = simulate_chain(seed=3, duration_s=20.0, offsets_deg=OFFSETS, disturb={"right_hand": (0.0, 20.0, 50.0, 0.55)})
    rec = sim.recording
    segs = _segments_of(rec, sim.suit)
    a = HeadingEstimator(segs, rec.rate_hz, CFG)
    a.update(rec.time_s, rec.quat, rec.mag, rec.gyr)
    b = HeadingEstimator(segs, rec.rate_hz, CFG)
    for i in range(0, rec.n_samples, 37):
        b.update(rec.time_s[i:i + 37], rec.quat[i:i + 37], rec.mag[i:i + 37], rec.gyr[i:i + 37])
    assert a.report().warnings == b.report().warnings and a.report().warnings


def test_a_disturbed_window_is_rejected_and_the_offset_holds():
    sim = simulate_chain(seed=4, offsets_deg=OFFSETS, disturb={"right_forearm": (12.0, 18.0, 40.0, 0.7)})
    res = estimate_headings(sim.recording, sim.suit, CFG)
    t = sim.recording.time_s
    win = (t > 12.5) & (t < 17.5)
    assert np.mean(res.flags[win, 2] & F.MAG_REJECTED > 0) > 0.95  # the disturbance is seen and left out
    assert np.mean(res.flags[~win & (t > 3), 2] & F.MAG_ACCEPTED > 0) > 0.9
    assert np.nanmax(_err(res, sim)[:, 2]) < 0.5  # and does not move the forearm's heading
    # Without the gate the same window drags the estimate.
    loose = estimate_headings(sim.recording, sim.suit, CFG.with_(gate=10.0))
    assert np.nanmax(_err(loose, sim)[:, 2]) > 3.0


def test_a_sensor_in_another_field_gets_no_correction_and_a_warning():
    sim = simulate_chain(seed=5, duration_s=15.0, offsets_deg=OFFSETS, disturb={"right_hand": (0.0, 15.0, 50.0, 0.55)})
    res = estimate_headings(sim.recording, sim.suit, CFG)
    hand = res.flags[:, 3]
    assert np.all(hand & F.NO_EVIDENCE) and np.mean(hand & F.FIELD_INCONSISTENT > 0) > 0.9
    assert np.all(np.isnan(res.recording.quat[:, 3]))  # "gap": no number is better than a wrong one
    assert np.nanmax(_err(res, sim)[:, :3]) < 0.5  # the other sensors are unaffected
    (w,) = [w for w in res.report.warnings if w.sensor == "right_hand"]
    assert w.start_s == 0.0 and w.end_s == pytest.approx(sim.recording.time_s[-1])
    assert "0.55x" in w.reason or "field strength 0.5" in w.reason, w.reason
    raw = estimate_headings(sim.recording, sim.suit, CFG.with_(unresolved="raw"))
    np.testing.assert_array_equal(raw.recording.quat[:, 3], sim.recording.quat[:, 3])  # passed through, flagged
    assert np.all(raw.flags[:, 3] & F.NO_EVIDENCE)


def test_the_session_prior_carries_a_hard_iron_offset_to_a_recording_where_the_sensor_stays_still():
    session = simulate_chain(seed=6, offsets_deg=OFFSETS, hard_iron={"right_upper_arm": B_UA})
    still = simulate_chain(seed=8, duration_s=12.0, offsets_deg={"right_upper_arm": -20.0, "right_forearm": 10.0},
                           hard_iron={"right_upper_arm": B_UA}, amp=0.0)
    prior = fit_magnetometer_prior([session.recording], [_segments_of(session.recording, session.suit)], CFG, "chest")
    # Shrunk a little towards zero by the 2 s zero prior (kept on real data: docs/validation.md).
    np.testing.assert_allclose(prior.sensors["right_upper_arm"].hard_iron, B_UA, atol=0.03)
    assert prior.sensors["right_upper_arm"].excitation_s > 10.0
    with_prior = _err(estimate_headings(still.recording, still.suit, CFG, prior), still)[:, 1]
    without = _err(estimate_headings(still.recording, still.suit, CFG), still)[:, 1]
    assert np.nanmax(with_prior) < 4.0, np.nanmax(with_prior)
    assert np.nanmin(without) > 8.0  # a still sensor cannot tell its offset from the field
    again = type(prior).from_dict(prior.to_dict())
    np.testing.assert_array_equal(again.sensors["right_upper_arm"].hard_iron, prior.sensors["right_upper_arm"].hard_iron)


def test_offline_variant_agrees_with_the_online_estimate(arm):
    on = estimate_headings(arm.recording, arm.suit, CFG)
    off = estimate_headings_offline(arm.recording, arm.suit, CFG)
    assert np.nanmax(_err(off, arm, after_s=0.0)) < 0.5  # constant offsets, from the first sample
    np.testing.assert_allclose(off.offset_rad[-1], on.offset_rad[-1], atol=np.radians(0.3))
    assert off.report.method.endswith("(offline)")


def test_missing_magnetometer_and_method_none():
    sim = simulate_chain(seed=9, duration_s=4.0, with_mag=False)
    with pytest.raises(InputError, match="needs magnetometer"):
        estimate_headings(sim.recording, sim.suit, CFG)
    res = estimate_headings(sim.recording, sim.suit, CFG.with_(method="none"))
    np.testing.assert_array_equal(res.recording.quat, sim.recording.quat)
    arm = simulate_chain(seed=9, duration_s=4.0)
    with pytest.raises(InputError, match="reference 'pelvis'"):
        estimate_headings(arm.recording, arm.suit, CFG.with_(reference="pelvis"))


def test_a_gap_stays_a_gap_and_does_not_enter_the_estimate(arm):
    rec = arm.recording
    q = rec.quat.copy()
    mag = rec.mag.copy()
    q[1000:1100, 2] = np.nan
    mag[2000:2100, 1] = np.nan
    res = estimate_headings(replace(rec, quat=q, mag=mag), arm.suit, CFG)
    assert np.all(np.isnan(res.recording.quat[1000:1100, 2])) and np.all(res.flags[1000:1100, 2] & F.GAP)
    assert not np.any(res.flags[2000:2100, 1] & (F.MAG_ACCEPTED | F.MAG_REJECTED))
    assert np.nanmax(_err(res, arm)) < 0.5


def test_for_suit_builds_the_live_estimator_from_sensor_ids(arm):
    rec = arm.recording
    est = HeadingEstimator.for_suit(arm.suit, rec.sensor_ids, rec.rate_hz, CFG)
    blk = est.update(rec.time_s, rec.quat, rec.mag, rec.gyr, acc=None)
    ref = estimate_headings(rec, arm.suit, CFG)
    np.testing.assert_array_equal(blk.q, ref.recording.quat)
    assert blk.frame == "common:chest" and est.report().frame == "common:chest"


def test_a_reference_without_readings_yet_leaves_the_others_waiting(arm):
    rec = arm.recording
    mag = rec.mag.copy()
    mag[:150, 0] = np.nan  # the chest's magnetometer starts late
    res = estimate_headings(replace(rec, mag=mag), arm.suit, CFG)
    assert np.all(np.isnan(res.recording.quat[:150, 1:])) and np.all(res.flags[:150, 1:] & F.NO_EVIDENCE)
    assert any("reference sensor chest" in w.reason for w in res.report.warnings)
    assert np.nanmax(_err(res, arm)) < 0.5


def test_normal_equations_of_every_sensor_at_once_are_each_sensors():
    """The epoch's batched normal equations, and the one-sensor form built on them, equal the
    model's per-sample sums (the oracle: Jᵀ J, Jᵀ y and yᵀ y sample by sample), zero weights included."""
    from ergocap.heading.magnetic import normal_equations, normal_equations_many
    from ergocap.rotations import as_matrix

    rng = np.random.default_rng(4)
    q = rng.normal(size=(60, 4, 4))
    R = as_matrix(q / np.linalg.norm(q, axis=-1, keepdims=True))
    m = rng.normal(size=(60, 4, 3))
    w = (rng.random((60, 4)) > 0.3).astype(float)
    w[:, 2] = 0.0  # a sensor without accepted samples this epoch
    N, g, W, yy = normal_equations_many(R, m, w)
    for j in range(4):
        # Residual R (m - b) - M = R m - [R, I] (b, M): per sample J = [R, I], target y = R m.
        No, go, yo = np.zeros((6, 6)), np.zeros(6), 0.0
        for k in range(60):
            J = np.hstack([R[k, j], np.eye(3)])
            y = R[k, j] @ m[k, j]
            No += w[k, j] * J.T @ J
            go += w[k, j] * J.T @ y
            yo += w[k, j] * y @ y
        one = normal_equations(R[:, j], m[:, j], w[:, j])
        for got_N, got_g, got_W, got_yy in ((N[j], g[j], W[j], yy[j]), one):
            np.testing.assert_allclose(got_N, No, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(got_g, go, rtol=1e-12, atol=1e-12)
            assert got_W == w[:, j].sum() and got_yy == pytest.approx(yo, rel=1e-12, abs=1e-12)
