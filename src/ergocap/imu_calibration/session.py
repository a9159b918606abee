"""Raw calibration sessions: the CSV + section-list form of the shared Ferraris session.

A session CSV has columns ``acc_x, acc_y, acc_z, gyr_x, gyr_y, gyr_z`` (any order,
extra columns ignored) and optionally ``time_s``; a section list is a JSON object
``{"x_p": {"start": 540, "end": 1271}, ...}`` of sample ranges (``end`` exclusive, as
Python slices and imucal use them) for the six static poses ``x_p, x_a, y_p, y_a,
z_p, z_a`` (``_p``: the axis points up, ``_a``: down) and the rotations ``x_rot,
y_rot, z_rot``.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..io.files import read_json_file
from ..io._text import read_lines
from ..io.recording import InputError, Recording

__all__ = ["read_session_csv", "read_sections", "STATIC_POSES", "ROTATIONS", "SECTIONS", "check_finite", "check_clipping"]

STATIC_POSES = ("x_p", "x_a", "y_p", "y_a", "z_p", "z_a")
ROTATIONS = ("x_rot", "y_rot", "z_rot")
SECTIONS = STATIC_POSES + ROTATIONS

ACC_COLS = ("acc_x", "acc_y", "acc_z")
GYR_COLS = ("gyr_x", "gyr_y", "gyr_z")
MAG_COLS = ("mag_x", "mag_y", "mag_z")


def check_finite(a: np.ndarray, where: str, field: str, first_line: int | None = None) -> None:
    """Raise :class:`InputError` naming the first non-finite sample (file line if known)."""
    bad = ~np.isfinite(a)
    if np.any(bad):
        i, k = (int(x) for x in np.argwhere(bad.reshape(len(a), -1))[0])
        pos = f"line {first_line + i}" if first_line is not None else f"sample {i}"
        raise InputError(f"{where}: {pos}: field {field!r} component {'xyz'[k % 3]} is not a number ({a.reshape(len(a), -1)[i, k]})")


def check_clipping(a: np.ndarray, where: str, field: str, run: int = 3, first_line: int | None = None,
                   full_scale: float | None = None, typical: float | None = None, min_ratio: float = 4.0) -> None:
    """Raise when a component sits at its extreme value for ``run`` samples or more in a row.

    A saturated ADC holds its limit: a flat top at the series' maximum (or minimum) is
    clipping, and any mean or integral over it is wrong. With ``full_scale`` given,
    any sample with ``|value| >= full_scale`` counts. Without it, a still sensor holds
    values too, so only limits above ``min_ratio`` times the ``typical`` norm (by
    default the median |a| of ``a``) count.

    Parameters
    ----------
    a : numpy.ndarray, shape (N, 3)
    where, field : str
        For the message.
    run : int
        Consecutive samples at the limit that count as clipping.
    """
    a = np.asarray(a, dtype=float)
    for k in range(a.shape[1]):
        col = a[:, k]
        for lim in (np.nanmax(col), np.nanmin(col)):
            if full_scale is not None:
                at = np.abs(col) >= full_scale
            else:
                # A still window holds values too; only a limit far above the
                # typical level of the series is a saturation.
                ref = typical if typical is not None else float(np.median(np.linalg.norm(a, axis=1)))
                if lim == 0 or abs(lim) < min_ratio * ref:
                    continue
                at = col == lim
            if at.sum() < run:
                continue
            d = np.diff(np.concatenate([[0], at.astype(np.int8), [0]]))
            starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
            long = np.flatnonzero(stops - starts >= run)
            if long.size:
                i = int(starts[long[0]])
                pos = f"line {first_line + i}" if first_line is not None else f"sample {i}"
                raise InputError(
                    f"{where}: {pos}: field {field!r} component {'xyz'[k]} is clipped (held at {col[i]:g} for "
                    f"{int(stops[long[0]] - starts[long[0]])} samples): the sensor saturated; repeat the session more gently"
                )
            if full_scale is not None:
                break


def read_session_csv(path: str | Path, rate_hz: float | None = None, acc_unit: str = "m/s^2",
                     gyr_unit: str = "deg/s", mag_unit: str | None = None, sensor_id: str | None = None,
                     rate_option: str = "--rate-hz") -> Recording:
    """Read a raw calibration session CSV into a one-sensor :class:`Recording`.

    Parameters
    ----------
    path : path-like
    rate_hz : float, optional
        Sample rate; required unless the file has a ``time_s`` column.
    acc_unit, gyr_unit, mag_unit : str
        Units of the raw columns (the shared imucal session is in m/s² and deg/s).
    sensor_id : str, optional
        Defaults to the file stem.
    rate_option : str
        The command-line option that gives ``rate_hz``, named when it is missing.

    Returns
    -------
    Recording
        ``quat`` all NaN (no fusion yet); ``source`` has the units and ``first_line``.

    Raises
    ------
    InputError
        Missing columns, non-numeric cells or NaN (naming file, line and field), no rate.
    """
    p = Path(path)
    try:  # any bytes: not UTF-8 becomes U+FFFD (the header or a cell then says what is wrong)
        rows = list(csv.reader(read_lines(p)))
    except csv.Error as e:  # a field past csv's limit, a NUL byte, …
        raise InputError(f"{p}: not a CSV table: {e}") from None
    if not rows:
        raise InputError(f"{p}: empty file")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in ACC_COLS + GYR_COLS if c not in header]
    if missing:
        raise InputError(f"{p}: line 1: missing column(s) {missing}; the header has {header}")
    cols = list(ACC_COLS + GYR_COLS) + (list(MAG_COLS) if all(c in header for c in MAG_COLS) else [])
    has_time = "time_s" in header
    if has_time:
        cols.append("time_s")
    idx = [header.index(c) for c in cols]
    data = np.empty((len(rows) - 1, len(cols)))
    for i, r in enumerate(rows[1:]):
        for j, c in zip(idx, range(len(cols))):
            try:
                data[i, c] = float(r[j])
            except (IndexError, ValueError):
                cell = r[j] if j < len(r) else "<missing>"
                raise InputError(f"{p}: line {i + 2}: field {cols[c]!r}: {cell!r} is not a number") from None
    if len(data) < 2:
        raise InputError(f"{p}: fewer than 2 samples")
    acc, gyr = data[:, 0:3], data[:, 3:6]
    check_finite(acc, str(p), "acc", first_line=2)
    check_finite(gyr, str(p), "gyr", first_line=2)
    mag = data[:, 6:9] if "mag_x" in cols else None
    if has_time:
        t = data[:, -1] - data[0, -1]
        check_finite(t[:, None], str(p), "time_s", first_line=2)
        rate = float(rate_hz) if rate_hz else float(1.0 / np.median(np.diff(t)))
    else:
        if not rate_hz:
            raise InputError(f"{p}: no 'time_s' column: give the sample rate ({rate_option}; the shared imucal session "
                             "is 102.4 Hz)")
        rate = float(rate_hz)
        t = np.arange(len(data)) / rate
    source = {"format": "imu_session_csv", "path": str(p), "first_line": 2, "acc_unit": acc_unit, "gyr_unit": gyr_unit}
    if mag is not None:
        if mag_unit is None:
            raise InputError(f"{p}: the file has magnetometer columns: give their unit")
        source["mag_unit"] = mag_unit
    n = len(data)
    return Recording(t, (sensor_id or p.stem,), np.full((n, 1, 4), np.nan), rate, acc=acc[:, None], gyr=gyr[:, None],
                     mag=None if mag is None else mag[:, None], source=source)


def read_sections(path: str | Path, n_samples: int | None = None, required: tuple[str, ...] = SECTIONS) -> dict[str, tuple[int, int]]:
    """Read a section list JSON (``{"x_p": {"start": 540, "end": 1271}, ...}``).

    Returns
    -------
    dict of str to (int, int)
        ``name -> (start, end)`` sample indices, end exclusive.

    Raises
    ------
    InputError
        Missing sections, non-integer or reversed bounds, bounds past ``n_samples``.
    """
    p = Path(path)
    d = read_json_file(p, "section list")
    if not isinstance(d, dict):
        raise InputError(f"{p}: expected an object of sections, got {type(d).__name__}")
    missing = [k for k in required if k not in d]
    if missing:
        raise InputError(f"{p}: missing section(s) {missing}; expected {list(required)}")
    out: dict[str, tuple[int, int]] = {}
    for k in required:
        v = d[k]
        try:
            a, b = v["start"], v["end"]
            if isinstance(a, bool) or isinstance(b, bool) or int(a) != a or int(b) != b:
                raise TypeError
            a, b = int(a), int(b)
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{p}: field {k!r}: expected {{\"start\": int, \"end\": int}}, got {v!r}") from None
        if not 0 <= a < b:
            raise InputError(f"{p}: field {k!r}: start {a} must be >= 0 and before end {b}")
        if n_samples is not None and b > n_samples:
            raise InputError(f"{p}: field {k!r}: end {b} is past the session's {n_samples} samples")
        out[k] = (a, b)
    return out
