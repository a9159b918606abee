"""OpenSim storage files: ``.sto`` tables, quaternion ``.sto`` (OpenSense input) and ``.mot``.

The format (OpenSim 4, ``STOFileAdapter``): ``key=value`` header lines up to a line
``endheader``, a tab-separated column header whose first column is ``time``, then one
row per time. A quaternion table (``DataType=Quaternion``) has one column per IMU whose
cells are ``w,x,y,z`` joined by commas. ``.mot`` is the same layout with
``inDegrees=yes|no`` saying whether rotational columns are in degrees.

Numbers are written with 17 significant digits, so write -> read is exact (quaternions up
to the 1-ulp renormalisation of :func:`check_quaternions`); gaps are
written as ``nan`` (OpenSim reads them as NaN).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._text import checked_quaternions, parse_numbers, read_lines
from .recording import InputError, Recording, check_rate

__all__ = [
    "OpenSimTable",
    "read_sto",
    "read_mot",
    "write_sto",
    "write_mot",
    "read_quaternion_sto",
    "write_quaternion_sto",
    "looks_like_opensim",
]

FORMAT = "opensim_sto"
Array = NDArray[np.float64]


@dataclass
class OpenSimTable:
    """A numeric OpenSim table.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (N,)
    columns : dict of str to numpy.ndarray, shape (N,)
        Every column but ``time``, in file order.
    header : dict of str to str
        The ``key=value`` header lines (``inDegrees``, ``DataRate``, ``name`` …).
    """

    time_s: Array
    columns: dict[str, Array]
    header: dict[str, str] = field(default_factory=dict)

    @property
    def in_degrees(self) -> bool | None:
        """``inDegrees`` of the header, or None if it has none."""
        v = self.header.get("inDegrees")
        return None if v is None else v.strip().lower() == "yes"


def looks_like_opensim(head: str) -> bool:
    """True if the start of a text file looks like an OpenSim ``.sto``/``.mot`` file."""
    return any(ln.strip().lower() == "endheader" for ln in head.splitlines()[:60])


def _split(path: str | Path) -> tuple[str, list[str], dict[str, str], int, list[str]]:
    """Header dict, column names and the index of the first data line."""
    where = str(path)
    lines = read_lines(path)
    header: dict[str, str] = {}
    end = None
    for i, ln in enumerate(lines):
        s = ln.strip()
        if s.lower() == "endheader":
            end = i
            break
        if "=" in s:
            k, v = s.split("=", 1)
            header[k.strip()] = v.strip()
    if end is None:
        raise InputError(f"{where}: no 'endheader' line; expected an OpenSim header ending with 'endheader'")
    if end + 1 >= len(lines) or not lines[end + 1].strip():
        raise InputError(f"{where}: line {end + 2}: expected the column header ('time<TAB>…') after 'endheader'")
    names = [c.strip() for c in lines[end + 1].split("\t")]
    if names[0].lower() != "time":
        raise InputError(f"{where}: line {end + 2}: first column must be 'time', got {names[0]!r}")
    if len(set(names)) != len(names):
        raise InputError(f"{where}: line {end + 2}: repeated column names in {names}")
    return where, lines, header, end + 2, names


def _rows(where: str, lines: list[str], start: int, names: list[str]) -> tuple[list[list[str]], list[int]]:
    rows, nums = [], []
    for i in range(start, len(lines)):
        if not lines[i].strip():
            continue
        parts = lines[i].rstrip("\r\n").split("\t")
        while len(parts) > len(names) and not parts[-1].strip():
            parts.pop()
        if len(parts) != len(names):
            raise InputError(
                f"{where}: line {i + 1}: expected {len(names)} tab-separated fields as in the header, "
                f"got {len(parts)}" + (" (truncated line?)" if len(parts) < len(names) else "")
            )
        rows.append(parts)
        nums.append(i + 1)
    if not rows:
        raise InputError(f"{where}: no data rows after the column header")
    return rows, nums


def _time(where: str, t: Array, nums: list[int]) -> Array:
    if np.isnan(t).any():
        i = int(np.argmax(np.isnan(t)))
        raise InputError(f"{where}: line {nums[i]}: column 'time': expected a number, got an empty/nan cell")
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0)) + 1
        raise InputError(f"{where}: line {nums[i]}: time {t[i]} is not after {t[i - 1]}; expected increasing times")
    return t


def read_sto(path: str | Path) -> OpenSimTable:
    """Read a numeric OpenSim ``.sto`` or ``.mot`` table.

    Parameters
    ----------
    path : str or Path
        Gzipped files are read transparently.

    Returns
    -------
    OpenSimTable
        Values as in the file (degrees if ``inDegrees=yes``).

    Raises
    ------
    InputError
        Missing ``endheader``/``time`` column, wrong field count, non-numeric cell,
        times that do not increase; the message names file and line.
    """
    where, lines, header, start, names = _split(path)
    if header.get("DataType", "").lower() == "quaternion":
        raise InputError(f"{where}: DataType=Quaternion: this is a quaternion table; use read_quaternion_sto")
    rows, nums = _rows(where, lines, start, names)
    a = parse_numbers(rows, nums, names, where)
    return OpenSimTable(_time(where, a[:, 0], nums), {n: a[:, j] for j, n in enumerate(names) if j}, header)


read_mot = read_sto


def _fmt(a: Array) -> NDArray[np.str_]:
    return np.char.mod("%.17g", np.asarray(a, dtype=float))


def _write(path: str | Path, header: Mapping[str, object], names: list[str], cols: list[NDArray[np.str_]]) -> None:
    for n in names:
        if not n or any(c in n for c in "\t\n\r"):
            raise InputError(f"column name {n!r}: expected a non-empty name without tabs or newlines")
    body = ["\t".join(r) for r in zip(*cols)]
    text = "".join(f"{k}={v}\n" for k, v in header.items()) + "endheader\n" + "\t".join(names) + "\n"
    Path(path).write_text(text + "\n".join(body) + ("\n" if body else ""))


def _columns(time_s: ArrayLike, columns: Mapping[str, ArrayLike]) -> tuple[Array, dict[str, Array]]:
    t = np.asarray(time_s, dtype=float)
    if t.ndim != 1 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise InputError("time_s: expected a 1-D array of finite, increasing times")
    out = {}
    for k, v in columns.items():
        a = np.asarray(v, dtype=float)
        if a.shape != t.shape:
            raise InputError(f"column {k!r}: expected shape {t.shape} like time_s, got {a.shape}")
        if k.lower() == "time":
            raise InputError("columns: 'time' is written from time_s; do not pass it as a column")
        out[k] = a
    return t, out


def write_sto(
    path: str | Path,
    time_s: ArrayLike,
    columns: Mapping[str, ArrayLike],
    header: Mapping[str, object] | None = None,
) -> None:
    """Write a numeric OpenSim ``.sto`` table.

    Parameters
    ----------
    path : str or Path
    time_s : array_like, shape (N,)
        Increasing times, written as the ``time`` column.
    columns : mapping of str to array_like, shape (N,)
        One column each, in mapping order; NaN is written ``nan``.
    header : mapping, optional
        Extra ``key=value`` header lines (e.g. ``{"inDegrees": "no"}``); ``name``,
        ``DataType``, ``version`` default to the file stem, ``double``, ``3``.
    """
    t, cols = _columns(time_s, columns)
    head: dict[str, object] = {"name": Path(path).stem, "DataType": "double", "version": 3}
    head.update(header or {})
    _write(path, head, ["time", *cols], [_fmt(t), *(_fmt(c) for c in cols.values())])


def write_mot(path: str | Path, time_s: ArrayLike, columns_deg: Mapping[str, ArrayLike], name: str | None = None) -> None:
    """Write joint angles as an OpenSim ``.mot`` motion (``inDegrees=yes``).

    Parameters
    ----------
    path : str or Path
    time_s : array_like, shape (N,)
    columns_deg : mapping of str to array_like, shape (N,)
        Angles in **degrees** (ergocap's ``*_deg`` columns), written under the given names.
    name : str, optional
        The header's ``name``; default the file name.
    """
    write_sto(path, time_s, columns_deg, {"inDegrees": "yes", "name": name or Path(path).name})


def read_quaternion_sto(path: str | Path) -> Recording:
    """Read an OpenSim quaternion table (e.g. OpenSense's ``*_orientations.sto``) as a Recording.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Recording
        One sensor per column (id = column label), ``quat`` from the ``w,x,y,z`` cells,
        ``time_s`` from ``time`` shifted to start at 0 (original in ``source["time_s"]``),
        ``rate_hz`` from ``DataRate`` (else from the times). ``source["ecs"]`` is not set:
        the table does not say which earth frame the quaternions are in.

    Raises
    ------
    InputError
        Naming file, line and column of a malformed cell or a non-unit quaternion.
    """
    where, lines, header, start, names = _split(path)
    if header.get("DataType", "quaternion").lower() != "quaternion":
        raise InputError(f"{where}: DataType={header['DataType']}: expected DataType=Quaternion")
    if len(names) < 2:
        raise InputError(f"{where}: line {start}: no sensor columns after 'time'")
    rows, nums = _rows(where, lines, start, names)
    t = _time(where, parse_numbers([[r[0]] for r in rows], nums, ["time"], where)[:, 0], nums)
    q = np.empty((len(rows), len(names) - 1, 4))
    for j, name in enumerate(names[1:], start=1):
        cells = []
        for r, ln in zip(rows, nums):
            parts = r[j].split(",")
            if len(parts) == 1 and parts[0].strip().lower() in ("", "nan"):
                parts = ["nan"] * 4
            if len(parts) != 4:
                raise InputError(f"{where}: line {ln}: column {name!r}: expected 'w,x,y,z' (4 numbers), got {r[j]!r}")
            cells.append(parts)
        q[:, j - 1] = checked_quaternions(
            parse_numbers(cells, nums, [f"{name}.{c}" for c in "wxyz"], where), nums, f"{where}: column {name!r}"
        )
    if "DataRate" in header:
        try:
            rate = float(header["DataRate"])
        except ValueError:
            raise InputError(f"{where}: DataRate={header['DataRate']!r}: expected a number") from None
        rate = check_rate(rate, f"{where}: DataRate={header['DataRate']}")
    elif len(t) > 1:
        rate = check_rate(1.0 / float(np.median(np.diff(t))), f"{where}: rate from the times")
    else:
        raise InputError(f"{where}: one row and no DataRate: cannot tell the sample rate")
    return Recording(
        time_s=t - t[0],
        sensor_ids=tuple(names[1:]),
        quat=q,
        rate_hz=rate,
        source={"format": FORMAT, "files": [where] * (len(names) - 1), "time_s": t, "header": header},
    )


def write_quaternion_sto(path: str | Path, recording: Recording) -> None:
    """Write a Recording's orientations as an OpenSim quaternion table (OpenSense input).

    Parameters
    ----------
    path : str or Path
    recording : Recording
        Columns are the sensor ids, cells ``w,x,y,z``; gaps are ``nan,nan,nan,nan``.
    """
    parts = [[_fmt(q[:, k]) for k in range(4)] for q in np.moveaxis(recording.quat, 1, 0)]
    cols = [np.array([",".join(c) for c in zip(*p)]) for p in parts]
    head = {"DataRate": repr(float(recording.rate_hz)), "DataType": "Quaternion", "version": 3}
    _write(path, head, ["time", *recording.sensor_ids], [_fmt(recording.time_s), *cols])
