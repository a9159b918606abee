"""The fast numeric path of the text readers (``_text.numeric_columns``) against the general path.

Oracle: the general path (``split_rows`` + ``parse_numbers``: per-cell ``float``), which
the readers took for every file before. The same file is read with the fast path and with
it switched off; the recordings (every array, NaN and sign of zero included) or the error
messages must be the same — on the bundled excerpt, on the full walking take, and on
edited copies with gaps, trailing separators, blank lines and bad cells, where the fast
path must hand over to the general one.
"""

from __future__ import annotations

import numpy as np
import pytest

from ergocap.io import InputError, read_trial, read_xsens_mt
from ergocap.io import _text, xsens_mt

from .helpers import MT

E6 = MT / "MT_012005D6_009-001_00B421E6.txt"


def _arrays(rec):
    return {k: getattr(rec, k) for k in ("quat", "acc", "gyr", "mag", "time_s", "packet_counter", "valid", "lines")
            if getattr(rec, k, None) is not None}


def _read(path, monkeypatch, fast: bool, reader=read_xsens_mt):
    calls = []
    real = _text.numeric_columns

    def spy(*a, **k):
        out = real(*a, **k) if fast else None
        calls.append(out is not None)
        return out

    monkeypatch.setattr(xsens_mt, "numeric_columns", spy)
    try:
        return reader(path), calls
    except InputError as e:
        return str(e), calls


def _assert_same(a, b):
    if isinstance(a, str) or isinstance(b, str):
        assert a == b
        return
    x, y = _arrays(a), _arrays(b)
    assert x.keys() == y.keys()
    for k in x:
        u, v = np.asarray(x[k]), np.asarray(y[k])
        assert u.dtype == v.dtype and u.shape == v.shape, k
        assert np.array_equal(u, v, equal_nan=True), k
        if u.dtype.kind == "f":
            assert np.array_equal(np.signbit(u), np.signbit(v)), k
    assert a.sensor_ids == b.sensor_ids
    _same_tree(a.source, b.source)


def _same_tree(a, b):
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys()
        for k in a:
            _same_tree(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b)
        for u, v in zip(a, b):
            _same_tree(u, v)
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
    else:
        assert a == b or (a != a and b != b)


def test_bundled_excerpt_takes_the_fast_path(monkeypatch):
    fast, calls = _read(E6, monkeypatch, True)
    assert calls == [True]
    slow, _ = _read(E6, monkeypatch, False)
    _assert_same(fast, slow)


def test_full_walking_take(shared_data, monkeypatch):
    folder = shared_data / "opensense_walking/xsens_mt_export"
    fast, calls = _read(folder, monkeypatch, True, read_trial)
    assert calls == [True] * 8  # SampleTimeFine is exported empty there: the gaps stay on the fast path
    slow, _ = _read(folder, monkeypatch, False, read_trial)
    _assert_same(fast, slow)


def _edit(tmp_path, edit):
    lines = E6.read_text(encoding="utf-8", errors="replace").splitlines()
    h = next(i for i, ln in enumerate(lines) if ln.startswith("PacketCounter"))
    edit(lines, h)
    p = tmp_path / E6.name
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


def _set(row, col, value):
    def edit(lines, h):
        cells = lines[h + 1 + row].split("\t")
        cells[col] = value
        lines[h + 1 + row] = "\t".join(cells)
    return edit


ACC_X, MAT11 = 14, 17
EDITS = {
    "gap in a matrix cell": (_set(5, MAT11, ""), True),
    "gap in acc": (_set(7, ACC_X, ""), True),
    "nan cell": (_set(3, ACC_X, "nan"), True),
    "trailing separators": (lambda ls, h: ls.__setitem__(slice(h, None), [ln + "\t\t" for ln in ls[h:]]), True),
    "sign of zero": (_set(2, ACC_X, "-0.000000"), True),
    "blank cell (spaces)": (_set(4, ACC_X, "   "), False),
    "underscore digits": (_set(4, ACC_X, "0_1"), False),
    "arabic digits": (_set(4, ACC_X, "\u0663"), False),
    "infinite": (_set(4, ACC_X, "inf"), False),
    "text": (_set(4, ACC_X, "abc"), False),
    "long cell": (_set(4, ACC_X, "1." + "0" * 70), False),
    "blank line": (lambda ls, h: ls.insert(h + 10, ""), False),
    "truncated line": (lambda ls, h: ls.__setitem__(h + 9, ls[h + 9].rsplit("\t", 3)[0]), False),
    "extra non-empty field": (lambda ls, h: ls.__setitem__(h + 9, ls[h + 9] + "\t1.0"), False),
    "counter not an integer": (_set(6, 0, "475.5"), True),
    "non-unit quaternion-matrix": (_set(6, MAT11, "0.5"), True),
}


@pytest.mark.parametrize("name", sorted(EDITS))
def test_edited_copies_agree(name, tmp_path, monkeypatch):
    edit, stays_fast = EDITS[name]
    p = _edit(tmp_path, edit)
    fast, calls = _read(p, monkeypatch, True)
    slow, _ = _read(p, monkeypatch, False)
    _assert_same(fast, slow)
    assert calls == [stays_fast], (name, calls)
