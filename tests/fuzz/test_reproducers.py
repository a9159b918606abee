"""Every reproducer of issue 11 as a regression test, plus the C3D files the fuzz run found that killed ezc3d.

Each states the input that used to crash, hang, raise the wrong type or be accepted as
garbage, and what ergocap does with it now.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from ergocap.errors import ConfigError, ErgocapError, InputError
from ergocap.io import read_c3d, read_movella_dot, read_mvnx, read_trial

HERE = Path(__file__).resolve().parent
REPRO = HERE / "reproducers"
FIX = HERE.parent / "fixtures"
C3D = FIX / "upperlimb_imu_optical" / "13.shoulderFlexion_first120.c3d"
DOT = FIX / "movella_dot" / "LFemur_20210820_202113_831.csv"


def _dot_rows(tmp_path, last_counter: str | None, n_rows: int = 38) -> Path:
    lines = DOT.read_text(encoding="latin-1").splitlines()
    h = next(i for i, ln in enumerate(lines) if ln.startswith("PacketCounter"))
    rows = lines[h + 1:h + 1 + n_rows]
    if last_counter is not None:
        rows[-1] = last_counter + rows[-1][rows[-1].index(","):]
    p = tmp_path / DOT.name
    p.write_text("\n".join(lines[:h + 1] + rows) + "\n", encoding="latin-1")
    return p


@pytest.mark.parametrize("counter", ["20000000", "999999999999"])
def test_a_corrupt_packet_counter_is_refused_not_millions_of_gap_rows(tmp_path, counter):
    """One PacketCounter cell of 20000000 in a 38-row DOT CSV gave 19,999,701 rows at 6.5e7 Hz
    (999999999999: a MemoryError asking for 29 TiB)."""
    p = _dot_rows(tmp_path, counter)
    with pytest.raises(InputError, match=rf"{p.name}: line \d+: the sample counter .* jumps by"):
        read_movella_dot(p)
    ok = read_movella_dot(_dot_rows(tmp_path, None))  # the same rows with their real counters read
    assert 38 <= ok.n_samples < 60 and ok.rate_hz == 60.0


def test_mvnx_frame_rate_of_1e12_is_refused(tmp_path):
    from tests.io.mvnx_fixture import make_mvnx

    q = np.tile([1.0, 0, 0, 0], (3, 1))
    p = make_mvnx(tmp_path / "t.mvnx", q, np.zeros((3, 3)), q, ["Pelvis"], ["Pelvis"])
    p.write_text(p.read_text().replace('frameRate="60"', 'frameRate="1e12"'))
    with pytest.raises(InputError, match=r"t.mvnx: <subject frameRate='1e12'>: sample rate 1e\+12 Hz"):
        read_mvnx(p)


def _recording_with(tmp_path, q_bad):
    from ergocap.io.packets import SensorPacket
    from ergocap.live.recorder import Recorder

    r = Recorder(tmp_path / "rec", meta={"rate_hz": 100.0})
    for i in range(20):
        q = np.array([[1.0, 0, 0, 0]]) if i != 7 else np.array([q_bad], dtype=float)
        r.write_packet(SensorPacket("w1", i / 100, i / 100, ("pelvis",), q, counter=i))
    r.close()
    return tmp_path / "rec"


@pytest.mark.parametrize("q_bad", [[1e300, 0, 0, 0], [1e200, 1e200, 0, 0], [np.inf, 0, 0, 0], [2.0, 0, 0, 0]])
def test_a_recorded_quaternion_of_1e300_is_a_gap_not_zeros(tmp_path, q_bad):
    """``[1e300, 0, 0, 0]`` came back ``[0, 0, 0, 0]`` marked valid."""
    from ergocap.io.live_recording import read_live_recording_trial

    rec = read_live_recording_trial(_recording_with(tmp_path, q_bad))
    assert not rec.valid[7, 0] and np.isnan(rec.quat[7, 0]).all()
    assert rec.valid[np.arange(20) != 7, 0].all() and rec.source["rejected_quaternions"] == 1


def test_a_warning_rule_with_a_nan_threshold_is_refused(tmp_path):
    """``above_deg = nan`` was accepted and never fired."""
    from ergocap.live.alerts import load_rules

    p = tmp_path / "rules.toml"
    for bad in ("nan", "inf", "-inf", '"60"', "true"):
        p.write_text(f'[[rule]]\nkind = "posture"\nangle = "trunk_flexion"\nabove_deg = {bad}\n')
        with pytest.raises(ConfigError, match=r"rules.toml: rule\[0\]: above_deg = .*expected a finite number"):
            load_rules(p)
    p.write_text('[[rule]]\nkind = "posture"\nangle = "trunk_flexion"\nabove_deg = 20\nfor_s = -1\n')
    with pytest.raises(ConfigError, match="for_s"):
        load_rules(p)


@pytest.mark.parametrize("keep", [3_000, 10_000, 36_000, 68_500])
def test_truncated_c3d_files_are_refused_with_the_frames_found(tmp_path, keep):
    """C3D files truncated anywhere between 3 and 69 kB loaded 2-104 of 120 frames without a word."""
    p = tmp_path / "t.c3d"
    p.write_bytes(C3D.read_bytes()[:keep])
    with pytest.raises(InputError, match=r"t.c3d: .*(truncated|past the end)"):
        read_c3d(p)
    if keep >= 3 * 512:  # the header and parameters survive: the frames there can be read, flagged
        m = read_c3d(p, allow_truncated=True)
        tr = m.source["truncated"]
        assert tr["frames_declared"] == 120 and tr["frames_found"] == m.positions_m.shape[0] < 120
        full = read_c3d(C3D)
        np.testing.assert_array_equal(m.positions_m, full.positions_m[:tr["frames_found"]])


def test_marker_positions_of_3e35_m_are_refused(tmp_path):
    from tests.io.c3d_files import write_c3d

    xyz = np.full((3, 2, 3), 100.0)
    xyz[1, 1] = [3e35 * 1e3, 0, 0]  # 3e35 m, in the file's millimetres
    p = write_c3d(tmp_path / "far.c3d", xyz, ["A", "B"])
    with pytest.raises(InputError, match=r"far.c3d: frame 2: marker 'B' .* further than 1000 m"):
        read_c3d(p)


@pytest.mark.parametrize("f", sorted(REPRO.glob("ezc3d_*.c3d")), ids=lambda f: f.name)
def test_c3d_files_that_killed_ezc3d(f):
    """Mutated C3D files on which ezc3d crashed (SIGSEGV) or did not return within 5 s (found by
    the fuzz run; tests/fuzz/engine.py): a clean error, or a plausible result, at once."""
    try:
        m = read_c3d(f)
    except InputError as e:
        assert f.name in str(e)
    else:
        assert np.all(~np.isfinite(m.positions_m) | (np.abs(m.positions_m) <= 1000))


def test_non_utf8_and_nested_configuration_files(tmp_path):
    from ergocap.calibration import BodyCalibration
    from ergocap.io import load_suit
    from ergocap.io.live_recording import read_live_recording

    (tmp_path / "s.toml").write_bytes(b'name = "ergonom\xeda"\n[segments]\npelvis = "P"\n')
    with pytest.raises(InputError, match=r"s.toml: line 1 \(byte 15\): byte 0xed is not UTF-8"):
        load_suit(tmp_path / "s.toml")
    (tmp_path / "deep.toml").write_text("x = " + "[" * 10_000 + "]" * 10_000 + "\n")
    with pytest.raises(InputError, match="nested 10000 levels deep"):
        load_suit(tmp_path / "deep.toml")
    (tmp_path / "c.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(InputError, match="c.json: byte 99999: nested 100000 levels deep"):
        BodyCalibration.load(tmp_path / "c.json")
    rec = tmp_path / "rec"
    rec.mkdir()
    (rec / "manifest.json").write_text('{"format": "ergocap-live-recording", "x": ' + "[" * 50_000 + "]" * 50_000 + "}")
    with pytest.raises(InputError, match=r"manifest.json: byte \d+: nested 50001 levels deep"):
        read_live_recording(rec)
    (tmp_path / "dotted.toml").write_text(".".join(["a"] * 5000) + " = 1\n[segments]\npelvis = 'P'\n")
    with pytest.raises(InputError, match="nests more than 64 levels"):
        load_suit(tmp_path / "dotted.toml")


@pytest.mark.parametrize("doc", [[], 1, "x", {"format": "ergocap.body_calibration", "version": 2, "segments": {"chest": 5}},
                                 {"format": "ergocap.body_calibration", "version": 2, "q_ECS_VCS": "id",
                                  "segments": {"chest": {"q_TRF_BCS": [1, 0, 0, 0]}}},
                                 {"format": "ergocap.body_calibration", "version": True, "segments": {}}])
def test_calibration_json_of_the_wrong_shape(tmp_path, doc):
    from ergocap.calibration import BodyCalibration

    p = tmp_path / "cal.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="cal.json"):
        BodyCalibration.load(p)


@pytest.mark.parametrize("inst", [[], {"matrix": "eye"}, {"matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "bias": [0, 0]},
                                  {"parameters": {"scale": [1, 1, 1]}}, {"parameters": []}, None])
def test_imu_calibration_of_the_wrong_shape(tmp_path, inst):
    from ergocap.imu_calibration.artifact import ImuCalibration

    p = tmp_path / "imu.json"
    p.write_text(json.dumps({"format": "ergocap.imu_calibration", "version": 1, "sensors": {"S": {"accelerometer": inst}}}))
    with pytest.raises(InputError, match="imu.json"):
        ImuCalibration.load(p)


def test_type_confusion_in_the_toml_loaders(tmp_path):
    from ergocap.ergonomics.niosh import load_lifting_tasks
    from ergocap.ergonomics.task import load_task
    from ergocap.io import load_suit
    from ergocap.live.config import LiveConfig
    from ergocap.loads.wrench import read_ft_pose

    cases = [
        (load_suit, '[segments]\npelvis = "P"\n[vcs]\nsegment = {a = 1}\n', ConfigError),
        (load_suit, 'vcs = "chest"\n[segments]\npelvis = "P"\n', ConfigError),
        (load_lifting_tasks, "lifts = [1, 2]\n", ConfigError),
        (load_lifting_tasks, '[[lifts]]\nload_kg = 1\nhorizontal_cm = 1\nvertical_cm = 1\ntravel_cm = 1\n'
                             'asymmetry_deg = 1\nfrequency_per_min = 1\nduration = {}\n', ConfigError),
        (load_task, 'table_version = []\n', ConfigError),
        (read_ft_pose, 'measures = {a = 1}\n', InputError),
        (LiveConfig.load, 'assembly_frames = [1, 2]\n', ConfigError),
        (LiveConfig.load, 'rate_hz = 1e12\n', ConfigError),
        (LiveConfig.load, 'late_frames = -1\n', ConfigError),
        (LiveConfig.load, '[ocra]\nchunk_frames = "x"\n', ConfigError),
    ]
    for i, (fn, text, err) in enumerate(cases):
        p = tmp_path / f"f{i}.toml"
        p.write_text(text)
        with pytest.raises(err, match=f"f{i}.toml"):
            fn(p)


def test_wrench_csv_that_is_not_text(tmp_path):
    from ergocap.loads.wrench import read_wrench_csv

    p = tmp_path / "FT.csv"
    p.write_bytes(b"time_s,fx_N,fy_N,fz_N,tx_Nm,ty_Nm,tz_Nm\n0,1,2,3,4,5,\x9f\n")
    with pytest.raises(InputError, match=r"FT.csv: line 2 \(byte \d+\): not UTF-8"):
        read_wrench_csv(p)
    p.write_text("time_s,fx_N\n" + "x" * 200_000 + "\n")
    with pytest.raises(InputError, match="FT.csv"):
        read_wrench_csv(p)


def test_a_gzip_bomb_and_a_damaged_gzip_stream(tmp_path, monkeypatch):
    import gzip

    import ergocap.io._text as text

    p = tmp_path / "x.csv.gz"
    p.write_bytes(gzip.compress(b"sep=,\n" + b"0" * 5_000_000))
    monkeypatch.setattr(text, "MAX_TEXT_BYTES", 1_000_000)
    with pytest.raises(InputError, match="more than 1000000 bytes once decompressed"):
        read_trial(p)
    monkeypatch.undo()
    data = bytearray(gzip.compress(DOT.read_bytes()))
    data[len(data) // 2] ^= 0xFF
    p.write_bytes(bytes(data))
    with pytest.raises(InputError, match="x.csv.gz: cannot read"):
        read_trial(p)


def test_a_recording_whose_sender_restarted_keeps_every_sample(tmp_path):
    """A sender whose counter returns to 0 within its first 2,000 frames: 1,000 of 1,000 new frames
    were dropped as duplicates (live and in the batch reader). Now a new epoch continues the record;
    and a lone counter 2**32-1 is dropped instead of opening a gap of 4e9 frames."""
    from ergocap.io.live_recording import read_live_recording_trial
    from ergocap.io.packets import SensorPacket
    from ergocap.live.recorder import Recorder

    r = Recorder(tmp_path / "rec", meta={"rate_hz": 100.0})
    q = np.array([[1.0, 0, 0, 0]])
    k = 0
    for epoch in range(2):
        for c in range(1000):
            r.write_packet(SensorPacket("w1", k / 100, k / 100, ("pelvis",), q * (1 if epoch == 0 else -1), counter=c))
            k += 1
            if epoch == 0 and c == 500:
                r.write_packet(SensorPacket("w1", 5.0, 5.0, ("pelvis",), q, counter=2**32 - 1))
    r.close()
    rec = read_live_recording_trial(tmp_path / "rec")
    assert rec.n_samples == 2000 and rec.valid.all()
    assert rec.source["epochs"] == 1 and rec.source["counter_rejected"] == 1 and rec.source["duplicates"] == 0
    assert (rec.quat[:1000, 0, 0] == 1).all() and (rec.quat[1000:, 0, 0] == -1).all()
    assert math.isclose(rec.time_s[-1], 19.99)


def test_the_running_ocra_never_raises_on_repeated_counters():
    """A restart made the running OCRA skip the new epoch, then raise ``ValueError: repeats may not
    contain negative values``."""
    from types import SimpleNamespace

    from ergocap.live.ocra_stage import OcraStage

    names = ("right_shoulder_flexion", "right_shoulder_abduction", "right_elbow_flexion", "right_wrist_flexion")
    st = OcraStage(chunk_frames=5)
    w = SimpleNamespace(name="w", model=object(), rate_hz=100.0, scores_running={}, ocra={})
    frames = [SimpleNamespace(counter=c, scores={}) for c in (0, 1, 2, 2, 3, 1, 4, 5, 5, 9)]
    for f in frames:
        st([w], [f], np.zeros((1, len(names))), names)
        st.run_due()
    out = st.finish(w)
    assert out["right"]["posture"]["multiplier"] is not None or "error" in out["right"]["posture"]


def test_every_reader_error_is_an_ergocap_error_naming_the_file(tmp_path):
    """A sweep of one damaged file per reader: the type is ErgocapError and the file is named."""
    from tests.fuzz.engine import build_case, write_case
    from tests.fuzz.targets import TARGETS

    for name, t in TARGETS.items():
        root = write_case(build_case(t, 1), tmp_path / name)
        try:
            t.read(t.entry(root))
        except ErgocapError as e:
            assert name in ("mvn_datagrams_to_engine", "motion_sdk_to_engine") or root.name in str(e) \
                or any(f in str(e) for f in (p.name for p in root.rglob("*"))), (name, str(e))


def test_a_parquet_recording_whose_times_go_back_is_refused_naming_the_file(tmp_path):
    """The long fuzz run (20,000 cases per reader): an integer cell set in ``time_s`` made the
    times go back, and the error did not name the file (Recording's own check said it)."""
    from ergocap.io.parquet import read_recording_parquet, write_recording_parquet
    from ergocap.io.recording import Recording

    n = 10
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1, 1))
    rec = Recording(time_s=np.arange(n) / 100.0, sensor_ids=("pelvis",), quat=q, rate_hz=100.0)
    p = tmp_path / "r.parquet"
    write_recording_parquet(p, rec)
    assert read_recording_parquet(p).n_samples == n
    import pyarrow.parquet as pq

    tab = pq.read_table(p)
    t = tab.column("time_s").to_numpy().copy()
    t[6] = t[5]
    tab = tab.set_column(tab.schema.get_field_index("time_s"), "time_s", __import__("pyarrow").array(t))
    pq.write_table(tab, p)
    with pytest.raises(InputError, match=r"r\.parquet: column 'time_s' must increase strictly; row 7"):
        read_recording_parquet(p)


def test_a_task_number_past_float_range_is_a_clean_error(tmp_path):
    """The long fuzz run: ``hours_without_adequate_recovery = 1`` followed by 400 digits raised
    OverflowError (int too large to convert to float) out of the task loader."""
    from ergocap.ergonomics.task import load_task

    src = Path(__file__).resolve().parents[2] / "examples" / "upperlimb_imu_optical" / "drinking_task.toml"
    text = src.read_text()
    assert "hours_without_adequate_recovery" in text
    import re

    bad = re.sub(r"hours_without_adequate_recovery\s*=\s*[0-9.]+", "hours_without_adequate_recovery = 1" + "0" * 400,
                 text)
    p = tmp_path / "task.toml"
    p.write_text(bad)
    with pytest.raises(ConfigError, match=r"task.toml.*hours_without_adequate_recovery.*expected a finite number"):
        load_task(p)
