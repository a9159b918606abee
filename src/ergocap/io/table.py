"""Plain column tables (joint angles, positions) as CSV: one header row, gaps as empty cells."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Mapping

import numpy as np
from numpy.typing import NDArray

from ._text import MAX_NUMBER_CHARS, read_lines
from .recording import InputError

__all__ = ["write_table_csv", "read_table_csv"]


def write_table_csv(path: str | Path, table: Mapping[str, NDArray], precision: int = 6) -> None:
    """Write equal-length 1-D columns to CSV; NaN (a gap) becomes an empty cell.

    Parameters
    ----------
    path : str or Path
    table : mapping of column name to 1-D array
    precision : int
        Significant digits after the decimal point.
    """
    names = list(table)
    cols = [np.asarray(table[n], dtype=float) for n in names]
    n = {len(c) for c in cols}
    if len(n) > 1:
        raise ValueError(f"columns differ in length: { {k: len(c) for k, c in zip(names, cols)} }")
    M = np.stack(cols, axis=1) if cols else np.zeros((0, 0))
    fmt = f"%.{precision}f"
    # One %-formatting of every cell (C speed; numpy's np.char.mod calls it per cell, 2 µs
    # each). "%f" never writes letters for a finite number, so every "nan"/"inf" in the
    # text is a whole cell: a gap, written empty.
    rows, k = M.shape
    text = ("\n".join([",".join([fmt] * k)] * rows) % tuple(M.ravel().tolist())) if rows and k else "\n" * (rows - 1)
    for token in ("-inf", "inf", "-nan", "nan"):
        text = text.replace(token, "")
    with open(path, "w", newline="") as fh:
        fh.write(",".join(names) + "\n")
        fh.write(text)
        fh.write("\n")


def read_table_csv(path: str | Path) -> dict[str, NDArray[np.float64]]:
    """Read a table written by :func:`write_table_csv` (empty cells become NaN).

    Raises
    ------
    InputError
        Naming the file and line of a malformed row.
    """
    path = Path(path)
    try:  # any bytes: not UTF-8 becomes U+FFFD, which the numeric parser then names with its line
        rows = list(csv.reader(read_lines(path)))
    except csv.Error as e:  # a field past csv's limit, a NUL byte, …
        raise InputError(f"{path}: not a CSV table: {e}") from None
    if not rows:
        raise InputError(f"{path}: empty file, expected a header row")
    names = rows[0]
    data = np.full((len(rows) - 1, len(names)), np.nan)
    for i, r in enumerate(rows[1:]):
        if len(r) != len(names):
            raise InputError(f"{path}: line {i + 2}: {len(r)} cells, expected {len(names)} as in the header")
        for j, cell in enumerate(r):
            if cell.strip():
                try:
                    x = float(cell) if len(cell) <= MAX_NUMBER_CHARS else math.nan
                except ValueError:
                    x = math.nan
                if not math.isfinite(x):  # a gap is an empty cell; nan, inf and words are not numbers
                    raise InputError(f"{path}: line {i + 2}, column {names[j]!r}: {cell[:40]!r} is not a finite "
                                     "number (a gap is an empty cell)") from None
                data[i, j] = x
    return {n: data[:, j] for j, n in enumerate(names)}
