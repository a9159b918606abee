"""``write_table_csv`` writes every cell as ``"%.{p}f" % value`` would, gaps (NaN, ±inf) as empty cells.

Oracle: the cell-by-cell formatting (``numpy.char.mod``, what the writer did before it
formatted the whole table in one call), and the reader reading back what was written.
"""

from __future__ import annotations

import numpy as np
import pytest

from ergocap.io.table import read_table_csv, write_table_csv


def _cell_by_cell(table, precision=6):
    names = list(table)
    M = np.stack([np.asarray(table[n], float) for n in names], axis=1) if names else np.zeros((0, 0))
    text = np.char.mod(f"%.{precision}f", M)
    text[~np.isfinite(M)] = ""
    return ",".join(names) + "\n" + "\n".join(",".join(row) for row in text) + "\n"


SPECIAL = np.array([np.nan, -np.nan, np.inf, -np.inf, -0.0, 0.0, 1e300, -1e-300, 2.5e-7, -5e-7, 0.1234565, 1.0])


@pytest.mark.parametrize("rows, cols, precision", [(0, 3, 6), (1, 1, 6), (4, 0, 6), (257, 22, 6), (50, 3, 3), (50, 2, 0)])
def test_same_text_as_cell_by_cell(rows, cols, precision, tmp_path):
    rng = np.random.default_rng(rows + cols)
    table = {f"c{j}": rng.normal(size=rows) * 10.0 ** rng.integers(-9, 9, size=rows) for j in range(cols)}
    if rows and cols:
        table["c0"][: min(rows, SPECIAL.size)] = SPECIAL[: min(rows, SPECIAL.size)]
    write_table_csv(tmp_path / "t.csv", table, precision=precision)
    assert (tmp_path / "t.csv").read_text() == _cell_by_cell(table, precision)


def test_round_trip_keeps_gaps(tmp_path):
    a = SPECIAL[np.abs(SPECIAL) != 1e300]  # 301 digits: longer than a number the reader takes
    table = {"a": a, "b": np.arange(a.size, dtype=float)}
    write_table_csv(tmp_path / "t.csv", table)
    back = read_table_csv(tmp_path / "t.csv")
    gap = ~np.isfinite(a)
    assert np.isnan(back["a"][gap]).all()
    assert np.array_equal(back["a"][~gap], [float("%.6f" % x) for x in a[~gap]])
    assert np.array_equal(back["b"], table["b"])
