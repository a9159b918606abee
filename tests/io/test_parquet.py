"""Parquet: a Recording and a plain table, losslessly."""

import numpy as np
import pytest

from ergocap.io import InputError, read_recording_parquet, read_table_parquet, read_trial, write_recording_parquet, write_table_parquet

from .helpers import DOT60, MT


def _equal(a, b):
    assert a.sensor_ids == b.sensor_ids and a.rate_hz == b.rate_hz
    for name in ("time_s", "quat", "acc", "gyr", "mag", "packet_counter"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            assert x.dtype == y.dtype, name
            np.testing.assert_array_equal(x, y, err_msg=name)  # bit for bit, NaN gaps included
    assert list(a.source) == list(b.source)
    for k in a.source:
        _same_value(a.source[k], b.source[k], k)


def _same_value(x, y, where):
    assert type(x) is type(y), where
    if isinstance(x, np.ndarray):
        assert x.dtype == y.dtype, where
        np.testing.assert_array_equal(x, y, err_msg=where)
    elif isinstance(x, dict):
        assert list(x) == list(y), where
        for k in x:
            _same_value(x[k], y[k], f"{where}.{k}")
    elif isinstance(x, (list, tuple)):
        assert len(x) == len(y), where
        for i, (u, v) in enumerate(zip(x, y)):
            _same_value(u, v, f"{where}[{i}]")
    else:
        assert x == y, where


@pytest.mark.parametrize("folder", [DOT60, MT])
def test_recording_round_trip(tmp_path, folder):
    r = read_trial(folder)
    r.source["extra"] = {"tuple": (1, 2.5), "array": np.arange(3, dtype=np.int32), "none": None}
    f = tmp_path / "r.parquet"
    write_recording_parquet(f, r)
    _equal(r, read_recording_parquet(f))


def test_columns_are_named_by_sensor(tmp_path):
    import pyarrow.parquet as pq

    r = read_trial(MT)
    write_recording_parquet(tmp_path / "r.parquet", r)
    names = pq.read_schema(tmp_path / "r.parquet").names
    assert names[:2] == ["time_s", "packet_counter"]
    assert "00B421E6_qw" in names and "00B421E6_acc_z" in names


def test_table_round_trip(tmp_path):
    t = {"time_s": np.arange(5) / 10, "right_elbow_flexion_deg": np.array([1.0, np.nan, 3, 4, 5]), "n": np.arange(5)}
    f = tmp_path / "t.parquet"
    write_table_parquet(f, t, metadata={"unit": "deg"})
    back, meta = read_table_parquet(f, with_metadata=True)
    assert list(back) == list(t) and meta == {"unit": "deg"}
    for k in t:
        assert back[k].dtype == t[k].dtype
        np.testing.assert_array_equal(back[k], t[k])


def test_bad_input(tmp_path):
    with pytest.raises(InputError, match="equal length"):
        write_table_parquet(tmp_path / "t.parquet", {"a": [1, 2], "b": [1]})
    f = tmp_path / "t.parquet"
    write_table_parquet(f, {"a": [1.0]})
    with pytest.raises(InputError, match="holds a 'table', expected a 'recording'"):
        read_recording_parquet(f)
    g = tmp_path / "junk.parquet"
    g.write_text("not parquet")
    with pytest.raises(InputError, match="junk.parquet: not a readable Parquet file"):
        read_recording_parquet(g)
    r = read_trial(MT)
    r.source["bad"] = object()
    with pytest.raises(InputError, match=r"source\['bad'\]: cannot store a object"):
        write_recording_parquet(tmp_path / "r.parquet", r)
