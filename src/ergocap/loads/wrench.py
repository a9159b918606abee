"""The external wrench at the hands: F/T recordings, the sensor pose, resampling.

FT.csv (one header row, comma separated, any column order)::

    time_s,fx_N,fy_N,fz_N,tx_Nm,ty_Nm,tz_Nm
    0.000,0.0,0.0,-2.94,0.0,0.0,0.0

Forces in newtons and moments in newton-metres **about the sensor origin**, both in the
sensor frame S. By default the wrench is the load the tool applies *to the hand(s)*
(``measures = "load_on_hand"`` in the pose file; ``"load_by_hand"`` flips it, as a sensor
mounted the other way round reports it). An empty cell is a gap (NaN), never zero.

POSE.toml (the sensor pose relative to each hand holding the tool, thesis 3.3.2)::

    measures = "load_on_hand"
    [hands.right]
    position_m = [0.0, 0.02, -0.08]   # sensor origin in the hand BCS (from the wrist)
    q_hand_sensor = [1.0, 0.0, 0.0, 0.0]   # q_BCS_S, Hamilton [w, x, y, z]
    share = 1.0

A one-hand tool is one ``[hands.<side>]`` table with ``share = 1``. A bimanual handle
lists both hands; each hand takes ``share`` of the force and the same share of the
moment, transported to its own grip (the shares sum to 1). The total wrench is then
exactly the sensor's; how a real subject splits it between the hands is not
observable from one sensor, so the split is an input (the thesis's symmetric grip: 0.5
each).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..io.files import read_toml_file
from ..io.recording import InputError

__all__ = ["WRENCH_COLUMNS", "WrenchSeries", "HandMount", "FtPose", "read_wrench_csv", "read_ft_pose",
           "resample_wrench", "write_wrench_csv"]

Array = NDArray[np.float64]

#: Columns of FT.csv after ``time_s``, in the order of the ``(N, 6)`` wrench arrays.
WRENCH_COLUMNS = ("fx_N", "fy_N", "fz_N", "tx_Nm", "ty_Nm", "tz_Nm")
_MEASURES = {"load_on_hand": 1.0, "load_by_hand": -1.0}


@dataclass
class WrenchSeries:
    """A wrench recording in the sensor frame.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (M,)
        Strictly increasing sample times, on the same clock as the IMU trial.
    wrench : numpy.ndarray, shape (M, 6)
        ``fx, fy, fz`` (N), ``tx, ty, tz`` (N·m, about the sensor origin); NaN in gaps.
    source : dict
    """

    time_s: Array
    wrench: Array
    source: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class HandMount:
    """The sensor pose relative to one hand and that hand's share of the load.

    Attributes
    ----------
    side : str
    position_m : numpy.ndarray, shape (3,)
        Sensor origin in the hand BCS, from the hand origin (the wrist).
    q_BCS_S : numpy.ndarray, shape (4,)
        Sensor frame in the hand BCS.
    share : float
    """

    side: str
    position_m: Array
    q_BCS_S: Array
    share: float


@dataclass(frozen=True)
class FtPose:
    """Where the F/T sensor is, for every hand that holds the tool.

    Attributes
    ----------
    hands : tuple of HandMount
    sign : float
        +1 when the file holds the load on the hand, -1 when it holds the hand's action.
    source : str
    """

    hands: tuple[HandMount, ...]
    sign: float = 1.0
    source: str = ""

    def mount(self, side: str) -> HandMount | None:
        """The mount of one hand, or None when that hand does not hold the tool."""
        return next((h for h in self.hands if h.side == side), None)


def read_wrench_csv(path: str | Path) -> WrenchSeries:
    """Read FT.csv (format in the module docstring).

    Raises
    ------
    InputError
        Naming the file, line and column: missing or unknown columns, a cell that is not a
        number, times that do not increase.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise InputError(f"{path}: cannot read the wrench file ({e.strerror})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw.count(b"\n", 0, e.start) + 1
        raise InputError(f"{path}: line {line} (byte {e.start}): not UTF-8 text; expected a CSV file") from None
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as e:  # a NUL byte, a field above the csv module's limit
        raise InputError(f"{path}: not a readable CSV file: {e}") from None
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise InputError(f"{path}: empty file, expected a header time_s,{','.join(WRENCH_COLUMNS)}")
    header = [c.strip() for c in rows[0]]
    expected = ("time_s",) + WRENCH_COLUMNS
    missing = [c for c in expected if c not in header]
    unknown = [c for c in header if c not in expected]
    if missing or unknown:
        raise InputError(
            f"{path}: line 1: header {header}: "
            + (f"missing {missing}" if missing else "")
            + ("; " if missing and unknown else "")
            + (f"unknown columns {unknown}" if unknown else "")
            + f"; expected the columns time_s,{','.join(WRENCH_COLUMNS)} (forces in N, moments in N·m, sensor frame)"
        )
    col = [header.index(c) for c in expected]
    data = np.full((len(rows) - 1, 7), np.nan)
    for i, r in enumerate(rows[1:]):
        line = i + 2
        if len(r) != len(header):
            raise InputError(f"{path}: line {line}: {len(r)} cells, expected {len(header)} as in the header")
        for j, c in enumerate(col):
            cell = r[c].strip()
            if not cell:
                if j == 0:
                    raise InputError(f"{path}: line {line}, column 'time_s': empty; every row needs a time")
                continue
            try:
                data[i, j] = float(cell)
            except ValueError:
                raise InputError(f"{path}: line {line}, column {expected[j]!r}: {cell!r} is not a number") from None
            if not np.isfinite(data[i, j]):
                raise InputError(f"{path}: line {line}, column {expected[j]!r}: {cell!r}; leave the cell empty for a gap")
    if data.shape[0] < 2:
        raise InputError(f"{path}: {data.shape[0]} data rows; a wrench series needs at least 2")
    dt = np.diff(data[:, 0])
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0))
        raise InputError(f"{path}: line {i + 3}, column 'time_s': {data[i + 1, 0]} is not after {data[i, 0]} (line {i + 2}); "
                         "times must increase strictly")
    return WrenchSeries(data[:, 0], data[:, 1:], {"path": str(path)})


def write_wrench_csv(path: str | Path, time_s: Array, wrench: Array, precision: int = 6) -> None:
    """Write a wrench series in the FT.csv format (NaN as empty cells)."""
    from ..io.table import write_table_csv

    w = np.asarray(wrench, dtype=float)
    write_table_csv(path, {"time_s": np.asarray(time_s, float), **{c: w[:, j] for j, c in enumerate(WRENCH_COLUMNS)}},
                    precision=precision)


def _vec(v: Any, n: int, where: str) -> Array:
    if not isinstance(v, list) or len(v) != n or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise InputError(f"{where}: {v!r}; expected a list of {n} numbers")
    return np.array(v, dtype=float)


def read_ft_pose(path: str | Path) -> FtPose:
    """Read POSE.toml (format in the module docstring).

    Raises
    ------
    InputError
        Naming the file and the key: TOML syntax (with its line), unknown keys, shares
        outside 0-1 or not summing to 1, a non-unit quaternion, a position further than
        0.5 m from the wrist.
    """
    path = Path(path)
    d = read_toml_file(path, "F/T pose file")
    unknown = [k for k in d if k not in ("measures", "hands")]
    if unknown:
        raise InputError(f"{path}: unknown keys {unknown}; expected 'measures' and [hands.right] / [hands.left] tables")
    measures = d.get("measures", "load_on_hand")
    if not isinstance(measures, str) or measures not in _MEASURES:
        raise InputError(f"{path}: measures = {measures!r}; expected one of {list(_MEASURES)}")
    hands = d.get("hands")
    if not isinstance(hands, dict) or not hands:
        raise InputError(f"{path}: no [hands.right] or [hands.left] table; say which hand holds the sensor")
    mounts = []
    for side, h in hands.items():
        where = f"{path}: hands.{side}"
        if side not in ("right", "left"):
            raise InputError(f"{where}: unknown hand; expected 'right' or 'left'")
        if not isinstance(h, dict):
            raise InputError(f"{where}: expected a table")
        bad = [k for k in h if k not in ("position_m", "q_hand_sensor", "share")]
        if bad:
            raise InputError(f"{where}: unknown keys {bad}; expected position_m, q_hand_sensor, share")
        pos = _vec(h.get("position_m", [0.0, 0.0, 0.0]), 3, f"{where}.position_m")
        if np.linalg.norm(pos) > 0.5:
            raise InputError(f"{where}.position_m = {pos.tolist()}: {np.linalg.norm(pos):.2f} m from the wrist; "
                             "expected metres in the hand BCS (under 0.5 m)")
        q = _vec(h.get("q_hand_sensor", [1.0, 0.0, 0.0, 0.0]), 4, f"{where}.q_hand_sensor")
        if abs(np.linalg.norm(q) - 1.0) > 1e-3:
            raise InputError(f"{where}.q_hand_sensor: norm {np.linalg.norm(q):.4f}; expected a unit quaternion [w, x, y, z]")
        share = h.get("share", 1.0 if len(hands) == 1 else None)
        if share is None:
            raise InputError(f"{where}.share: missing; with two hands give each hand's share of the load (e.g. 0.5)")
        if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0.0 <= share <= 1.0:
            raise InputError(f"{where}.share = {share!r}: expected a number between 0 and 1")
        mounts.append(HandMount(side, pos, q / np.linalg.norm(q), float(share)))
    total = sum(m.share for m in mounts)
    if abs(total - 1.0) > 1e-6:
        raise InputError(f"{path}: the hands' shares sum to {total:g}; expected 1 (the sensor's whole load is on the hands)")
    return FtPose(tuple(mounts), _MEASURES[measures], str(path))


@dataclass
class Resampled:
    """A wrench series on the kinematics clock and how it got there.

    Attributes
    ----------
    wrench : numpy.ndarray, shape (N, 6)
        NaN on frames outside the recording or inside a gap.
    note : str
        One line for the output: rates, method, number of NaN frames and why.
    n_missing : int
    """

    wrench: Array
    note: str
    n_missing: int


def resample_wrench(series: WrenchSeries, time_s: Array, max_gap_s: float | None = None) -> Resampled:
    """Linear interpolation of a wrench series onto the kinematics clock.

    Parameters
    ----------
    series : WrenchSeries
    time_s : numpy.ndarray, shape (N,)
        Kinematics frame times (same clock as ``series.time_s``).
    max_gap_s : float, optional
        Two consecutive wrench samples further apart than this are a gap: frames between
        them get NaN, not an interpolated number. Default 2.5 wrench sample intervals
        (median).

    Returns
    -------
    Resampled
        Frames outside ``series`` or in a gap (including NaN samples) are NaN; the note
        states the rates and how many frames were left without a wrench.
    """
    t = np.asarray(series.time_s, float)
    w = np.asarray(series.wrench, float)
    tn = np.asarray(time_s, float)
    dt_med = float(np.median(np.diff(t)))
    gap = 2.5 * dt_med if max_gap_s is None else float(max_gap_s)
    idx = np.clip(np.searchsorted(t, tn, side="right") - 1, 0, t.size - 2)
    frac = ((tn - t[idx]) / (t[idx + 1] - t[idx]))[:, None]
    out = w[idx] * (1.0 - frac) + w[idx + 1] * frac
    exact = np.isclose(frac[:, 0], 0.0)  # on a sample: its own value, even if the next one is missing
    out[exact] = w[idx[exact]]
    out[exact & ~np.isfinite(w[idx]).all(axis=1)] = np.nan
    outside = (tn < t[0] - 1e-9) | (tn > t[-1] + 1e-9)
    in_gap = ~exact & ((t[idx + 1] - t[idx]) > gap)
    out[outside | in_gap] = np.nan
    n_nan = int((~np.isfinite(out).all(axis=1)).sum())
    rate = 1.0 / dt_med
    kin_rate = 1.0 / float(np.median(np.diff(tn))) if tn.size > 1 else float("nan")
    n_gaps = int(((np.diff(t) > gap) | ~np.isfinite(w[1:]).all(axis=1)).sum())
    note = (f"wrench {series.source.get('path', '')}: {t.size} samples at {rate:.4g} Hz linearly resampled onto "
            f"{tn.size} kinematics frames at {kin_rate:.4g} Hz")
    if n_nan:
        note += (f"; {n_nan} frames have no wrench (outside {t[0]:.3f}-{t[-1]:.3f} s: {int(outside.sum())}, "
                 f"in {n_gaps} gaps longer than {gap:.4g} s or empty cells: {n_nan - int(outside.sum())}) "
                 "and their torques are empty cells")
    return Resampled(out, note, n_nan)
