"""``read_trial(..., until_s=T)``: a take read up to a calibration window's end gives that window's samples exactly.

``calibrate-body`` (heading method ``none``) needs only its windows; the reader then stops
about a second after ``T``. The window cut from the shorter recording must equal the one
cut from the whole take in every array; where the reader cannot be sure of that (no rate
header, files that start too far apart, a cut that makes the reading fail) it reads the
take whole, so results and errors are the whole take's. What changes, by design: rows
after the cut are not checked (a corrupt row late in the take no longer stops a
calibration from its first second; ``kinematics`` on the take still refuses it).
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from ergocap.io import InputError, read_trial

from .helpers import MT, edit_lines

ARRAYS = ("time_s", "quat", "acc", "gyr", "mag", "packet_counter")


def _same_window(a, b, t0: float, t1: float, same_files: bool = True) -> None:
    wa, wb = a.window(t0, t1), b.window(t0, t1)
    for k in ARRAYS:
        x, y = getattr(wa, k), getattr(wb, k)
        assert (x is None) == (y is None), k
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=k)
    assert wa.sensor_ids == wb.sensor_ids and wa.rate_hz == wb.rate_hz
    for k, v in wb.source.items():
        if isinstance(v, np.ndarray):  # per-sample arrays of the take as read (a window keeps them whole)
            n = len(wa.source[k])
            assert n == a.n_samples and n <= len(v), k
            np.testing.assert_array_equal(wa.source[k], v[:n], err_msg=k)
        elif k != "files" or same_files:
            assert wa.source[k] == v, k


@pytest.mark.parametrize("t1", [0.2, 0.3, 0.5])
def test_the_window_is_the_whole_takes(t1):
    whole = read_trial(MT)
    cut = read_trial(MT, until_s=t1)
    assert cut.source["read_until_s"] == t1 and "read_until_s" not in whole.source
    assert t1 < cut.time_s[-1] < whole.time_s[-1]  # it did stop early, past the window
    _same_window(cut, whole, 0.0, t1)
    _same_window(cut, whole, 0.1, t1)


def test_full_walking_take(shared_data):
    take = shared_data / "opensense_walking" / "xsens_mt_export"
    whole = read_trial(take)
    cut = read_trial(take, until_s=1.0)
    assert cut.n_samples < whole.n_samples / 10
    _same_window(cut, whole, 0.0, 1.0)


@pytest.mark.parametrize("past", [5.0, float("inf")])
def test_a_window_past_the_end_reads_the_whole_take(past):
    whole = read_trial(MT)
    got = read_trial(MT, until_s=whole.time_s[-1] + past)
    assert "read_until_s" not in got.source and got.n_samples == whole.n_samples


def test_files_that_start_far_apart_are_read_whole(tmp_path):
    # One sensor starts 1.5 s late: the others' first rows do not reach the window's end
    # on the common grid, so the reader goes back to the whole take.
    d = tmp_path / "take"
    shutil.copytree(MT, d)
    late = sorted(d.glob("*.txt"))[2]
    edit_lines(late, late, {i: None for i in range(7, 7 + 150)})
    whole = read_trial(d)
    got = read_trial(d, until_s=0.2)
    assert "read_until_s" not in got.source and got.n_samples == whole.n_samples
    _same_window(got, whole, 0.0, 0.2)


def test_no_rate_header_reads_the_whole_take(tmp_path):
    d = tmp_path / "take"
    shutil.copytree(MT, d)
    for f in d.glob("*.txt"):
        edit_lines(f, f, {2: None})  # "// Update Rate: 100.0Hz"
    with pytest.raises(InputError) as whole_err:  # no rate and no SampleTimeFine
        read_trial(d)
    with pytest.raises(InputError) as cut_err:
        read_trial(d, until_s=0.3)
    assert str(cut_err.value) == str(whole_err.value)
    for f in d.glob("*.txt"):  # the device clock instead (10 kHz ticks): the rate is estimated from the whole take
        lines = f.read_text().splitlines()
        edit_lines(f, f, {i + 1: "\t".join([c[0], str(1_000_000 + 100 * (int(c[0]) - 400))] + c[2:])
                          for i, ln in enumerate(lines) if i >= 5 and (c := ln.split("\t"))})
    whole = read_trial(d)
    got = read_trial(d, until_s=0.3)
    assert whole.rate_hz == 100.0 and "read_until_s" not in got.source and got.n_samples == whole.n_samples
    _same_window(got, whole, 0.0, whole.time_s[-1])


def test_an_error_before_the_cut_is_the_whole_takes(tmp_path):
    d = tmp_path / "take"
    shutil.copytree(MT, d)
    f = sorted(d.glob("*.txt"))[0]
    lines = f.read_text().splitlines()
    cells = lines[20].split("\t")
    cells[-1] = "x1.5"
    edit_lines(f, f, {21: "\t".join(cells)})
    with pytest.raises(InputError) as whole:
        read_trial(d)
    with pytest.raises(InputError) as cut:
        read_trial(d, until_s=0.3)
    assert str(cut.value) == str(whole.value) and "line 21" in str(whole.value)


def test_rows_after_the_cut_are_not_checked(tmp_path):
    d = tmp_path / "take"
    shutil.copytree(MT, d)
    f = sorted(d.glob("*.txt"))[0]
    n = len(f.read_text().splitlines())
    edit_lines(f, f, {n: "00999\t\t\t"})  # a truncated last line, as a crashed recording leaves
    with pytest.raises(InputError, match="truncated"):
        read_trial(d)
    _same_window(read_trial(d, until_s=0.3), read_trial(MT), 0.0, 0.3, same_files=False)
