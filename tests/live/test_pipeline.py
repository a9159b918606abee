"""Live pipeline: parity with the batch path, faults, per-sensor assembly, live calibration.

The parity evidence: the bundled drinking trial (4 Movella DOT IMUs, 120 Hz, 2999 frames)
replayed packet by packet through :class:`LivePipeline` gives the joint angles,
positions and segment orientations of :func:`compute_kinematics` to 1e-9, the posture
exposure of :func:`exposure_batch`, and the RULA/REBA scores of the batch scorers.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ergocap.body.model import build_body_model
from ergocap.calibration import calibrate
from ergocap.io import load_suit, read_trial
from ergocap.kinematics import compute_kinematics
from ergocap.io.packets import recording_packets
from ergocap.live import (
    CalibrationSession,
    LivePipeline,
    LiveConfig,
    ZoneSpec,
    default_score_stages,
    exposure_batch,
)
from ergocap.live.types import SensorPacket

EX = Path(__file__).resolve().parents[2] / "examples" / "upperlimb_imu_optical"


def _read(name: str):
    return read_trial(EX / "trials" / name, format="movella_dot")


@pytest.fixture(scope="module")
def setup():
    # The engine under test, in the DOTs' own frames: the heading stage's live = batch is
    # tests/pipeline/test_parity.py's.
    suit = replace(load_suit(EX / "suit.toml"), heading={})
    body = build_body_model(list(suit.segments), 1.75)
    cal = calibrate(suit, {"npose": _read("01_N_cali").window(0, 1)}, {"elbow_flexion": _read("02_eFlexCali"),
                    "elbow_pronation": _read("03_eProCali"), "wrist_flexion": _read("04_wFlexCali"),
                    "wrist_deviation": _read("05_wDevCali")}, body=body)
    rec = _read("18_drinking")
    cols = suit.match(rec)
    smap = {rec.sensor_ids[c]: s for s, c in cols.items()}
    batch = compute_kinematics(rec, suit, cal, body)
    return suit, body, cal, rec, smap, batch


def _pipeline(setup, **kw):
    suit, body, cal, rec, smap, _ = setup
    cfg = kw.pop("config", None) or LiveConfig(rate_hz=rec.rate_hz)
    return LivePipeline(suit, body, kw.pop("calibration", cal), cfg, sensor_segments=smap, **kw)


def _stack(frames, attr):
    return np.stack([getattr(f, attr) for f in frames])


def test_parity_with_batch_kinematics_and_scores(setup):
    suit, body, cal, rec, smap, batch = setup
    stages = default_score_stages()
    pl = _pipeline(setup, score_stages=stages)
    out = []
    for p in recording_packets(rec):
        out += pl.push(p)
    assert len(out) == rec.n_samples
    np.testing.assert_allclose(_stack(out, "angles_rad"), batch.angles_rad, atol=1e-9, rtol=0)
    np.testing.assert_allclose(_stack(out, "positions_m"), batch.positions_m, atol=1e-9, rtol=0)
    np.testing.assert_allclose(_stack(out, "q_VCS_BCS"), batch.q_VCS_BCS, atol=1e-9, rtol=0)
    w = pl.workers["w1"]
    assert w.model.angle_names == batch.angle_names
    # Posture exposure: the same frame counts per zone as the batch twin.
    live, ref = w.exposure(), exposure_batch(batch.angles_rad, batch.angle_names, pl.config.zones, rec.rate_hz)
    np.testing.assert_array_equal(live.zone_frames, ref.zone_frames)
    np.testing.assert_array_equal(live.covered_frames, ref.covered_frames)
    assert live.to_dict() == ref.to_dict()
    assert live.zone_frames.sum() == rec.n_samples * len(live.specs)
    # Scores: per frame equal to the batch scorers; the running histogram is their distribution.
    if not stages:
        pytest.skip("ergocap.ergonomics has no RULA/REBA")
    from ergocap.ergonomics.rula import RulaConfig, rula_scores

    ref_rula = rula_scores(batch.angles_rad, batch.angle_names, RulaConfig(side="right"))
    live_rula = np.array([f.scores["rula"] for f in out])
    np.testing.assert_array_equal(live_rula, np.where(ref_rula.valid, ref_rula.score, np.nan))
    assert w.scores_running["rula_max"] == ref_rula.score[ref_rula.valid].max()
    assert w.scores_running["rula_mean"] == pytest.approx(ref_rula.score[ref_rula.valid].mean(), abs=1e-12)
    for st in stages:  # every stage through its own batch entry point
        ref = st.batch(batch.angles_rad, batch.angle_names)
        np.testing.assert_array_equal(np.array([f.scores[st.name] for f in out]), ref)


def test_batched_ticks_equal_one_frame_at_a_time(setup):
    """Several workers' frames through one kernel call give the same numbers."""
    _, _, _, rec, _, batch = setup
    pl = _pipeline(setup)
    packets = [list(recording_packets(rec.window(0, 3), worker=f"w{i}")) for i in range(5)]
    out = []
    for k in range(len(packets[0])):
        for i in range(5):
            pl.ingest(packets[i][k])
        assert pl.pending == 5
        out += pl.flush()
    n = len(packets[0])
    for i in range(5):
        ang = np.stack([f.angles_rad for f in out if f.worker == f"w{i}"])
        np.testing.assert_allclose(ang, batch.angles_rad[:n], atol=1e-9, rtol=0)


def _faulty_stream(rec, seed=3):
    """Packets with 10 % loss, reordering, duplicates, NaN and non-unit quaternions and a
    sensor that stops for 0.5 s and comes back; also the truth of what was done."""
    rng = np.random.default_rng(seed)
    n = rec.n_samples
    q = rec.quat.copy()
    lost = rng.random(n) < 0.10
    lost[:5] = False
    nan_rows = (rng.random(n) < 0.03) & ~lost
    nonunit_rows = (rng.random(n) < 0.03) & ~lost & ~nan_rows
    q[nan_rows, 2] = np.nan
    q[nonunit_rows, 1] *= 1.5
    stop = slice(600, 660)  # the hand sensor (column 3) stops for 0.5 s
    pk = []
    for i in range(n):
        if lost[i]:
            continue
        ids, qq = rec.sensor_ids, q[i]
        if stop.start <= i < stop.stop:
            ids, qq = ids[:3], qq[:3]
        pk.append(SensorPacket("w1", float(rec.time_s[i]), float(rec.time_s[i]), tuple(ids), qq, counter=i))
    order = list(range(len(pk)))
    for j in range(10, len(pk) - 2, 37):  # swap neighbours: late by one frame
        order[j], order[j + 1] = order[j + 1], order[j]
    stream = [pk[j] for j in order]
    dups = rng.choice(len(stream), size=60, replace=False)
    for j in sorted(dups, reverse=True):
        stream.insert(int(j) + 1, stream[int(j)])
    return stream, lost, nan_rows, nonunit_rows, stop


def test_faults_are_flagged_never_numbers(setup):
    suit, body, cal, rec, smap, batch = setup
    stream, lost, nan_rows, nonunit_rows, stop = _faulty_stream(rec)
    pl = _pipeline(setup)
    out = []
    for p in stream:
        out += pl.push(p)
    st, w = pl.stats, pl.workers["w1"]
    got = {f.counter: f for f in out}
    assert len(got) == len(out) == int((~lost).sum())  # every received frame once
    assert st.dropped_duplicate == 60
    assert st.frames_lost == int(lost.sum()) == w.frames_lost
    assert st.frames_late > 0 and st.dropped_late == 0
    assert st.quat_nan == int(nan_rows.sum()) and st.quat_nonunit == int(nonunit_rows.sum())
    # The batch path on the same take with NaN where the live path saw a gap gives the same angles.
    q = rec.quat.copy()
    q[nan_rows, 2] = np.nan
    q[nonunit_rows, 1] = np.nan
    q[stop, 3] = np.nan
    ref = compute_kinematics(replace(rec, quat=q), suit, cal, body)
    idx = np.array(sorted(got))
    live = np.stack([got[i].angles_rad for i in idx])
    np.testing.assert_allclose(live, ref.angles_rad[idx], atol=1e-9, rtol=0)
    # NaN, never a number, where a sensor was missing; finite elsewhere.
    assert np.isnan(got[620].angles_rad[w.model.angle_names.index("right_wrist_flexion")])
    assert np.isfinite(got[620].angles_rad[w.model.angle_names.index("right_elbow_flexion")])
    # Coverage says which spans the figures could not cover.
    cov = w.coverage()
    assert cov["frames_lost"] == int(lost.sum())
    assert sum(s["frames"] for s in cov["lost_spans"]) == int(lost.sum())
    hand = [g for g in cov["sensor_gaps"] if g["segment"] == "right_hand" and g["from_counter"] <= 600 < g["to_counter"]]
    assert hand and hand[0]["to_counter"] >= 660
    ex = w.exposure()
    ref_ex = exposure_batch(ref.angles_rad[idx], ref.angle_names, pl.config.zones, rec.rate_hz)
    np.testing.assert_array_equal(ex.zone_frames, ref_ex.zone_frames)
    np.testing.assert_array_equal(ex.uncovered_frames, ref_ex.uncovered_frames + int(lost.sum()))
    d = ex.to_dict()["right_wrist_flexion"]
    assert d["uncovered_s"] == pytest.approx((int(lost.sum()) + ref_ex.uncovered_frames[3]) / rec.rate_hz)
    assert 0.8 < d["coverage"] < 0.95


def test_per_sensor_packets_are_assembled_by_counter(setup):
    _, _, _, rec, _, batch = setup
    pl = _pipeline(setup)
    rng = np.random.default_rng(0)
    out = []
    n = 400
    for i in range(n):
        for j in rng.permutation(4):
            out += pl.push(SensorPacket("w1", float(rec.time_s[i]), 0.0, (rec.sensor_ids[j],), rec.quat[i, j:j + 1],
                                        counter=i))
    out += pl.push(SensorPacket("w1", 0.0, 0.0, (rec.sensor_ids[0],), rec.quat[0, :1], counter=0))  # duplicate
    assert pl.stats.dropped_duplicate == 1
    ang = np.stack([f.angles_rad for f in sorted(out, key=lambda f: f.counter)])
    np.testing.assert_allclose(ang, batch.angles_rad[:n], atol=1e-9, rtol=0)
    # A sensor sample that never comes: the frame is completed with a gap two frames later.
    for i in (n, n + 1, n + 2):
        for j in range(4 if i != n else 3):
            out += pl.push(SensorPacket("w1", float(rec.time_s[i]), 0.0, (rec.sensor_ids[j],), rec.quat[i, j:j + 1],
                                        counter=i))
    f = [f for f in out if f.counter == n][0]
    assert f.valid.tolist() == [True, True, True, False]


def test_bad_packets_are_counted_and_dropped(setup):
    _, _, _, rec, _, _ = setup
    pl = _pipeline(setup)
    ids = rec.sensor_ids
    good = SensorPacket("w1", 0.0, 0.0, ids, rec.quat[0], counter=0)
    assert len(pl.push(good)) == 1
    bad = [
        SensorPacket("w1", 0.01, 0.0, ids, np.zeros((3, 4)), counter=1),  # shape does not match the sensors
        SensorPacket("w1", 0.01, 0.0, ids, "garbage", counter=1),  # type: ignore[arg-type]
        SensorPacket("w1", "noon", 0.0, ids, rec.quat[1], counter=1),  # type: ignore[arg-type]
        SensorPacket("w1", 0.01, 0.0, (), np.zeros((0, 4)), counter=1),
    ]
    for p in bad:
        assert pl.push(p) == []
    assert pl.stats.dropped_malformed == 4
    unk = SensorPacket("w1", 0.01, 0.0, ids + ("XYZ",), np.vstack([rec.quat[1], [[1, 0, 0, 0]]]), counter=1)
    assert len(pl.push(unk)) == 1 and pl.stats.dropped_unknown_sensor == 1
    only_unknown = SensorPacket("w1", 0.02, 0.0, ("XYZ",), np.array([[1.0, 0, 0, 0]]), counter=2)
    assert pl.push(only_unknown) == [] and pl.stats.dropped_unknown_sensor == 2
    # A lone counter far ahead of the stream (a garbage datagram) is dropped, not 9997 lost frames.
    assert pl.push(SensorPacket("w1", 100.0, 0.0, ids, rec.quat[5], counter=10_000)) == []
    assert len(pl.push(SensorPacket("w1", 0.03, 0.0, ids, rec.quat[3], counter=3))) == 1
    assert pl.stats.counter_rejected == 1 and pl.workers["w1"].frames_lost == 1  # counter 2 had no known sensor
    # A sender restart (its counter back to 0, then counting on) is a new epoch once
    # confirmed by consecutive counters: its frames continue the worker's record.
    for c in range(4, 40):
        pl.push(SensorPacket("w1", c / 120, 0.0, ids, rec.quat[c], counter=c))
    out = []
    for c in range(6):
        out += pl.push(SensorPacket("w1", 50.0 + c / 120, 0.0, ids, rec.quat[40 + c], counter=c))
    assert pl.stats.counter_resets == 1
    assert [f.counter for f in out] == [40, 41, 42, 43, 44, 45] and pl.workers["w1"].frames_lost == 1


def test_zone_config_from_toml(tmp_path):
    p = tmp_path / "live.toml"
    p.write_text('rate_hz = 60\n[[zones]]\nangle = "right_elbow_flexion"\nbounds_deg = [30, 90]\n')
    cfg = LiveConfig.load(p)
    assert cfg.rate_hz == 60 and cfg.zones == (ZoneSpec("right_elbow_flexion", (30.0, 90.0)),)
    p.write_text('[[zones]]\nangle = "x"\nbounds_deg = [30, 10]\n')
    with pytest.raises(ValueError, match="must increase"):
        LiveConfig.load(p)
    p.write_text('speed = 3\n')
    with pytest.raises(ValueError, match="unknown keys"):
        LiveConfig.load(p)


def test_live_calibration_equals_batch_calibration(setup):
    """Windows captured from the stream give the calibration of the batch path on the same samples."""
    suit, body, cal, rec, smap, _ = setup
    npose = _read("01_N_cali").window(0, 1)
    flex = _read("02_eFlexCali")
    m1, m2 = suit.match(npose), suit.match(flex)
    pl = LivePipeline(suit, body, None, LiveConfig(rate_hz=120.0),
                      sensor_segments={**{npose.sensor_ids[c]: s for s, c in m1.items()},
                                       **{flex.sensor_ids[c]: s for s, c in m2.items()}})
    sess = CalibrationSession(pl, "w1")
    assert [s.name for s in sess.steps] == ["npose", "elbow_flexion"]
    c = 0
    for name, take in (("npose", npose), ("elbow_flexion", flex)):
        sess.start_capture(name)
        for i in range(take.n_samples):
            out = pl.push(SensorPacket("w1", 1000.0 * (name != "npose") + float(take.time_s[i]), 0.0, take.sensor_ids,
                                       take.quat[i], counter=c))
            c += 1
            assert out[0].angles_rad is None  # not calibrated yet: validated, no angles
        assert sess.stop_capture() == take.n_samples
    live = sess.compute()
    ref = calibrate(suit, {"npose": npose}, {"elbow_flexion": flex}, body=body)
    for seg in suit.segments:
        a, b = live.segments[seg].q_TRF_BCS, ref.segments[seg].q_TRF_BCS
        assert min(np.abs(a - b).max(), np.abs(a + b).max()) < 1e-9
    sess.install()
    st = sess.status()
    assert st["done"] and set(st["quality"]["segments"]) == set(suit.segments)
    out = pl.push(SensorPacket("w1", 2000.0, 0.0, flex.sensor_ids, flex.quat[0], counter=c))
    assert out[0].angles_rad is not None and np.isfinite(out[0].angles_rad).all()


def test_live_calibration_reports_missing_steps(setup):
    suit, body, *_ = setup
    pl = LivePipeline(suit, body, None)
    sess = CalibrationSession(pl, "w1")
    with pytest.raises(ValueError, match="not captured"):
        sess.compute()
    sess.start_capture("npose")
    sess.stop_capture()
    sess.start_capture("elbow_flexion")
    sess.stop_capture()
    with pytest.raises(ValueError, match="record the step again"):
        sess.compute()
    with pytest.raises(ValueError, match="not one of"):
        sess.start_capture("yoga")


def test_parity_loads_and_ocra_with_a_synthetic_wrench(setup):
    """The drinking trial with a synthetic 3 kg load (the bundled cup wrench x10, one F/T
    sample per frame) through the live loads and OCRA stages gives the batch path's joint
    moments (and their external-wrench part), %MVC (force share of the external part),
    Table 12 force multiplier and Table 8 posture multiplier."""
    from ergocap.ergonomics.ocra import ForceExposure, PostureConfig, PostureExposure, mvc_from_torques
    from ergocap.live.alerts import AlertEngine, rules_from_dicts
    from ergocap.live import LoadsSettings, LoadsStage, OcraStage
    from ergocap.loads import LoadsConfig, compute_loads, read_ft_pose, read_wrench_csv
    from ergocap.loads.wrench import WrenchSeries

    suit, body, cal, rec, smap, batch = setup
    pose = read_ft_pose(EX / "cup_pose.toml")
    cup = read_wrench_csv(EX / "cup_wrench.csv")
    t = rec.time_s
    wrench = 10.0 * np.stack([np.interp(t - t[0], cup.time_s, cup.wrench[:, i]) for i in range(6)], axis=1)
    loads = LoadsStage(body, LoadsSettings(worker="w1", mass_kg=75.0), pose)
    ocra = OcraStage(loads=loads)
    pl = _pipeline(setup, score_stages=[loads, *default_score_stages(), ocra])
    eng = AlertEngine(rules_from_dicts([{"id": "shoulder_load", "kind": "torque", "joint": "right_shoulder",
                                         "share": 0.5, "for_s": 0.5}]))
    out, alerts = [], []
    for i, p in enumerate(recording_packets(rec)):
        loads.push_wrench("w1", wrench[i, :3], wrench[i, 3:], p.arrival_time_s)  # the F/T sample of this frame
        fr = pl.push(p)
        alerts += eng.evaluate(pl.workers["w1"], fr)
        out += fr
    pl.finish_stages()
    # Joint moments: the batch kernel with the batch derivatives (gyroscopes, centred quintic SG).
    ref = compute_loads(batch, body, LoadsConfig(mass_kg=75.0), WrenchSeries(t, wrench), pose, rec, suit, cal)
    assert loads.names == ref.names
    np.testing.assert_allclose(_stack(out, "torques_Nm"), ref.torques_Nm, atol=1e-9, rtol=0)
    np.testing.assert_allclose(_stack(out, "torques_external_Nm"), ref.external_torques_Nm, atol=1e-9, rtol=0)
    # Eq. 12 is linear in the wrench: the rest is the arm's own weight and motion (no wrench).
    ref0 = compute_loads(batch, body, LoadsConfig(mass_kg=75.0), None, pose, rec, suit, cal)
    np.testing.assert_allclose(ref.body_torques_Nm, ref0.torques_Nm, atol=1e-9, rtol=0)
    # Force share per frame (%MVC, Eq. 11, of the external part) and the running force exposure.
    ref_mvc, _ = mvc_from_torques(ref.external_torques_Nm, ref.names, loads.limits, "right")
    np.testing.assert_allclose([f.scores["mvc_pct:right"] for f in out], ref_mvc, atol=1e-9, rtol=0)
    fe = ForceExposure()
    fe.update(ref_mvc)
    live = pl.workers["w1"].ocra["right"]
    assert live["force"]["frames"] == fe.frames == rec.n_samples
    assert live["force"]["mvc_mean_pct"] == pytest.approx(fe.mean_pct, abs=1e-9)
    assert live["force"]["multiplier"] == fe.multiplier()[0]
    assert 20 < fe.mean_pct < 80  # a load that matters, not a trivial zero
    # Posture multiplier and every share: the stateful stage fed in chunks equals one batch call.
    pe = PostureExposure(PostureConfig("right", batch.angle_names))
    pe.update(batch.angles_rad)
    pr = pe.result()
    assert live["posture"]["multiplier"] == pr.multiplier and live["posture"]["driver"] == pr.driver
    assert live["posture"]["shares"] == pr.shares and live["posture"]["gap_share"] == pr.gap_share
    assert pl.workers["w1"].scores_running["ocra_pom:right"] == pr.multiplier
    # Torque rules see the shares (half a filter window late): the load raises a warning.
    raised = [a for a in alerts if a.rule == "shoulder_load" and a.state == "raised"]
    assert raised and raised[0].value > 0.5


def test_ocra_posture_with_lost_and_late_frames_equals_batch_with_gaps(setup):
    """Faults: lost frames are NaN rows for the posture stage, late ones inside a chunk are sorted in."""
    from ergocap.ergonomics.ocra import PostureConfig, PostureExposure
    from ergocap.live import OcraStage

    suit, body, cal, rec, smap, batch = setup
    stream, lost, nan_rows, nonunit_rows, stop = _faulty_stream(rec)
    ocra = OcraStage(chunk_frames=40)
    pl = _pipeline(setup, score_stages=[ocra])
    for p in stream:
        pl.push(p)
    pl.finish_stages()
    q = rec.quat.copy()
    q[nan_rows, 2] = np.nan
    q[nonunit_rows, 1] = np.nan
    q[stop, 3] = np.nan
    q[lost] = np.nan
    ref = compute_kinematics(replace(rec, quat=q), suit, cal, body)
    last = max(i for i in range(rec.n_samples) if not lost[i])
    pe = PostureExposure(PostureConfig("right", ref.angle_names))
    pe.update(ref.angles_rad[: last + 1])
    pr = pe.result()
    live = pl.workers["w1"].ocra["right"]
    assert live["late_skipped"] == 0
    assert live["posture"]["multiplier"] == pr.multiplier
    assert live["posture"]["shares"] == pr.shares  # exact: the same frames in the same order
    assert live["posture"]["gap_share"] == pr.gap_share
