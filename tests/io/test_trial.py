"""read_trial: format detection, folders of per-sensor files, alignment, gaps, gzip."""

import shutil

import numpy as np
import pytest

from ergocap.io import InputError, detect_format, read_movella_dot, read_trial, read_xsens_mt, write_recording_parquet

from .helpers import DOT60, MT, STO, UPPERLIMB, edit_lines, gzip_copy

REPO = UPPERLIMB.parents[2]


def test_detect_format(tmp_path):
    assert detect_format(next(UPPERLIMB.glob("*.csv"))) == "movella_dot"
    assert detect_format(next(DOT60.glob("*.csv"))) == "movella_dot"
    assert detect_format(next(MT.glob("*.txt"))) == "xsens_mt"
    assert detect_format(STO) == "opensim_sto"
    assert detect_format(next(UPPERLIMB.glob("*.c3d"))) == "c3d"
    assert detect_format(gzip_copy(next(MT.glob("*.txt")), tmp_path / "a.txt.gz")) == "xsens_mt"
    assert detect_format(UPPERLIMB / "README.md") is None


def test_dot_folder_aligned_by_time_stamps():
    """DOT packet counters restart per file; the synchronised SampleTimeFine aligns the files."""
    r = read_trial(UPPERLIMB)  # 4 CSVs, a .c3d, LICENSE and README are left alone
    assert r.source["alignment"] == "time_stamp" and r.rate_hz == 120.0
    assert [f.split("/")[-1][:4] for f in r.source["files"]] == ["1TRK", "3RUA", "4RLA", "5RHA"]
    assert r.n_samples == 171 and r.valid.all()  # common range of the 4 windows
    t = r.source["sample_time_fine"]  # (N, S), µs, original
    assert np.abs(t - t[:, :1]).max() < 0.5 * 1e6 / 120  # every row is one instant
    pc = r.source["packet_counter"]
    assert not np.all(pc == pc[:, :1])  # ...which the per-file counters are not
    assert r.packet_counter is None and r.time_s[0] == 0.0
    np.testing.assert_allclose(np.diff(r.time_s), 1 / 120)
    # each column equals its file read alone, shifted to the common start
    one = read_movella_dot(r.source["files"][1])
    k = int(np.nanargmin(np.abs(one.source["sample_time_fine"][:, 0] - t[0, 1])))
    np.testing.assert_array_equal(r.quat[:, 1], one.quat[k : k + 171, 0])


def test_dot_folder_with_lost_packets():
    r = read_trial(DOT60)
    assert r.sensor_ids == ("LFemur", "LTibia", "Pelvis", "RFemur", "RTibia") and r.rate_hz == 60.0
    assert r.valid[:, 1:].all() and (~r.valid[:, 0]).sum() > 10
    t = r.source["sample_time_fine"]
    ok = np.isfinite(t)
    assert np.all(np.abs(t - np.nanmean(t, axis=1, keepdims=True))[ok] < 0.5 * 1e6 / 60)
    assert np.isnan(r.quat[~r.valid]).all()


def test_mt_folder_aligned_by_packet_counter():
    r = read_trial(MT)
    assert r.source["alignment"] == "packet_counter" and r.rate_hz == 100.0
    assert r.packet_counter[0] == 486 and r.packet_counter[-1] == 664  # latest start, earliest end
    assert r.n_samples == 179 and r.valid.all()
    for j, f in enumerate(r.source["files"]):
        one = read_xsens_mt(f)
        rows = np.searchsorted(one.packet_counter, r.packet_counter)
        np.testing.assert_array_equal(r.quat[:, j], one.quat[rows, 0])


def test_missing_samples_become_gaps_not_numbers(tmp_path):
    for f in MT.glob("*.txt"):
        shutil.copy(f, tmp_path / f.name)
    f = tmp_path / "MT_012005D6_009-001_00B42268.txt"  # counters 480-667
    edit_lines(f, f, {7 + 20: None, 7 + 21: None})  # drop counters 500, 501
    r = read_trial(tmp_path)
    j = r.sensor_ids.index("00B42268")
    miss = r.packet_counter[~r.valid[:, j]]
    assert list(miss) == [500, 501] and r.valid.sum() == r.valid.size - 2
    assert np.isnan(r.acc[~r.valid[:, j], j]).all()


def test_gzip_folder_and_ignored_files(tmp_path):
    for f in UPPERLIMB.glob("*.csv"):
        gzip_copy(f, tmp_path / (f.name + ".gz"))
    shutil.copy(UPPERLIMB / "README.md", tmp_path / "notes.txt")
    a, b = read_trial(UPPERLIMB), read_trial(tmp_path)
    np.testing.assert_array_equal(a.quat, b.quat)
    assert b.sensor_ids == a.sensor_ids and "notes.txt" in b.source["ignored_files"]


def test_single_files_and_parquet(tmp_path):
    r = read_trial(MT / "MT_012005D6_009-001_00B421E6.txt")
    assert r.n_samples == 200 and r.source["format"] == "xsens_mt"
    assert read_trial(STO).source["format"] == "opensim_sto"
    write_recording_parquet(tmp_path / "r.parquet", r)
    assert read_trial(tmp_path / "r.parquet").n_samples == 200


def test_errors(tmp_path):
    with pytest.raises(InputError, match="no such file or folder"):
        read_trial(tmp_path / "nothing")
    with pytest.raises(InputError, match="no recording files found"):
        read_trial(tmp_path)
    shutil.copy(next(MT.glob("*.txt")), tmp_path)
    shutil.copy(next(DOT60.glob("*.csv")), tmp_path)
    with pytest.raises(InputError, match="mixed formats"):
        read_trial(tmp_path)
    with pytest.raises(InputError, match="format = 'csv'"):
        read_trial(tmp_path, format="csv")
    assert read_trial(tmp_path, format="xsens_mt").source["format"] == "xsens_mt"  # the other file is left alone


def test_truncated_gzip(tmp_path):
    f = gzip_copy(next(DOT60.glob("*.csv")), tmp_path / "a.csv.gz")
    f.write_bytes(f.read_bytes()[:-200])
    with pytest.raises(InputError, match=r"a.csv.gz: cannot read"):
        read_trial(f)


def test_files_that_do_not_overlap(tmp_path):
    a, b = sorted(DOT60.glob("*.csv"))[1:3]
    shutil.copy(a, tmp_path / a.name)
    lines = b.read_text().splitlines()
    shifted = [",".join([c[0], str(int(c[1]) + 10**8), *c[2:]]) for c in (ln.split(",") for ln in lines[12:])]
    (tmp_path / b.name).write_text("\n".join(lines[:12] + shifted) + "\n")
    with pytest.raises(InputError, match="do not overlap in time"):
        read_trial(tmp_path)


def test_sample_time_fine_wrap(tmp_path):
    """SampleTimeFine is uint32 µs and wraps every 71.6 min: within a file and between files
    (RTibia starts 20 ms before the wrap, RFemur 13 ms after it)."""
    for f in sorted(DOT60.glob("R*.csv")):
        lines = f.read_text().splitlines()
        rows = []
        for ln in lines[12:]:
            c = ln.split(",")
            c[1] = str((int(c[1]) - 3343411218 + 2**32 - 20_000) % 2**32)
            rows.append(",".join(c))
        (tmp_path / f.name).write_text("\n".join(lines[:12] + rows) + "\n")
    r = read_trial(tmp_path)
    ref = read_trial(DOT60).select(["RFemur", "RTibia"])
    assert r.valid.all() and r.n_samples == 147
    np.testing.assert_array_equal(r.quat, ref.quat)


def test_all_shared_trials(shared_data):
    for d in sorted((shared_data / "upperlimb_imu_optical/trials").iterdir()):
        r = read_trial(d)
        assert len(r.sensor_ids) == 4 and r.rate_hz == 120.0 and r.valid.all(), d.name
        t = r.source["sample_time_fine"]
        assert np.abs(t - t[:, :1]).max() < 0.5 * 1e6 / 120, d.name


def test_bundled_gzip_example():
    trials = REPO / "examples" / "upperlimb_imu_optical" / "trials"
    if not trials.is_dir():
        pytest.skip(f"{trials} not present")
    for d in sorted(p for p in trials.iterdir() if p.is_dir()):
        r = read_trial(d)
        assert len(r.sensor_ids) == 4 and r.valid.all(), d.name
