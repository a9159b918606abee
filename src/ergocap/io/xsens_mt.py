"""Xsens MT Manager text exports (``MT_<master>_<take>_<device>.txt``), one file per sensor.

Layout: ``//`` header lines (``// Update Rate: 100.0Hz``, ``// Filter Profile: …``), a
tab-separated column header, then one row per sample; cells of unused columns are
empty. Columns read when present:

=============================  ===============================================  ==========
column                         meaning                                          stored as
=============================  ===============================================  ==========
PacketCounter                  uint16, one counter for all sensors of an        ``packet_counter`` (unwrapped), ``source["packet_counter"]``
                               Awinda take
SampleTimeFine                 device clock in 10 kHz ticks (100 µs), uint32    ``source["sample_time_fine"]``
Quat_q0..Quat_q3               ``q_ECS_TRF`` ``[w, x, y, z]``                   ``quat``
Mat[i][j] (column-major)       ``R_ECS_TRF``, element row i, column j           ``quat`` (if no Quat_*)
Roll, Pitch, Yaw               degrees, R = Rz(yaw) Ry(pitch) Rx(roll)          ``quat`` (if neither)
Acc_X..Acc_Z                   specific force in TRF, m/s²                      ``acc``
Gyr_X..Gyr_Z                   angular velocity in TRF, rad/s                   ``gyr``
Mag_X..Mag_Z                   magnetic field in TRF, a.u.                      ``mag``
=============================  ===============================================  ==========

Evidence for the matrix reading (``tests/io/test_xsens_mt.py``): with
``R[i-1, j-1] = Mat[i][j]`` (the columns listed ``Mat[1][1] Mat[2][1] Mat[3][1] …``),
the quaternion of ``R`` equals OpenSim's ``XsensDataReader`` output of the same files
(``walking_orientations.sto``) to 4e-16 on all 8 sensors and 2432 frames, while the
transpose differs by up to 180°; and ``R @ acc`` at rest is ``[0, 0, +9.8]``, so ``R``
maps TRF to a z-up ECS: ``R = R_ECS_TRF``. MT Manager's default ECS is ENU.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from ..rotations import from_euler, from_matrix
from ._streams import Stream, align, header_rate_hz, unwrap
from ._text import cell, checked_quaternions, numeric_columns, parse_numbers, read_lines, split_rows, stem
from .recording import InputError, Recording

__all__ = ["read_xsens_mt", "looks_like_xsens_mt"]

FORMAT = "xsens_mt"
_MAT = tuple(f"Mat[{i}][{j}]" for j in (1, 2, 3) for i in (1, 2, 3))  # column-major, as exported
_GROUPS = {
    "quat": ("Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3"),
    "mat": _MAT,
    "euler": ("Roll", "Pitch", "Yaw"),
    "acc": ("Acc_X", "Acc_Y", "Acc_Z"),
    "gyr": ("Gyr_X", "Gyr_Y", "Gyr_Z"),
    "mag": ("Mag_X", "Mag_Y", "Mag_Z"),
}
_DEVICE = re.compile(r"_([0-9A-Fa-f]{8})$")
#: A rotation matrix whose columns are further than this from orthonormal is a corrupt
#: row, not rounding (the export prints 6 decimals).
ORTHONORMAL_TOLERANCE = 1e-2


def looks_like_xsens_mt(head: str) -> bool:
    """True if the start of a text file looks like an MT Manager text export."""
    body = [ln for ln in head.lstrip("\ufeff").splitlines() if ln.strip() and not ln.startswith("//")]
    keys = ("PacketCounter", "Quat_q0", "Mat[1][1]", "Roll", "Acc_X")
    return bool(body) and "\t" in body[0] and any(k in body[0] for k in keys)


def _header(lines: list[str]) -> tuple[int, dict[str, str]]:
    info: dict[str, str] = {}
    i = 0
    while i < len(lines) and (lines[i].startswith("//") or not lines[i].strip()):
        text = lines[i][2:].strip()
        if ":" in text:
            k, v = text.split(":", 1)
            info[k.strip()] = v.strip()
        i += 1
    return i, info


#: Rows read past ``until_s`` by :func:`read_stream` (a second, plus a few rows): the files of
#: one take start up to this much apart and still give the whole window (else the caller
#: reads them whole).
PREFIX_SLACK_S = 1.0
PREFIX_SLACK_ROWS = 16


def read_stream(path: str | Path, until_s: float | None = None) -> Stream:
    """Parse one MT Manager text export into a :class:`~ergocap.io._streams.Stream` (no alignment).

    With ``until_s`` and an ``Update Rate`` header, only the first
    ``(until_s + PREFIX_SLACK_S) × rate + PREFIX_SLACK_ROWS`` data lines are parsed (the
    rows after them are not read, nor checked): what a calibration window that ends at
    ``until_s`` needs (:func:`ergocap.io.trial.read_trial`).
    """
    where = str(path)
    lines = read_lines(path)
    h, info = _header(lines)
    if until_s is not None and math.isfinite(until_s) and (rate := header_rate_hz(info, "Update Rate", where)) is not None:
        del lines[h + 1 + math.ceil((until_s + PREFIX_SLACK_S) * rate) + PREFIX_SLACK_ROWS:]
    if h >= len(lines):
        raise InputError(f"{where}: no column header after the '//' lines; expected e.g. 'PacketCounter<TAB>…<TAB>Mat[1][1]…'")
    sep = "\t" if "\t" in lines[h] else ("," if "," in lines[h] else ";")
    names = [c.strip() for c in lines[h].split(sep)]
    while names and not names[-1]:
        names.pop()
    col = {n: j for j, n in enumerate(names)}
    # Every column read below, converted at once when the block is plain (the usual
    # export); otherwise the general path, which names the first bad cell.
    read = [c for cols in _GROUPS.values() for c in cols if c in col] + [
        c for c in ("PacketCounter", "SampleTimeFine") if c in col]
    fast = numeric_columns(lines, h + 1, sep, len(names), [col[c] for c in read], allow_extra_empty=True)
    if fast is not None:
        values, nums = fast
        at = {c: k for k, c in enumerate(read)}

        def numbers(cols: tuple[str, ...]) -> np.ndarray:
            return np.ascontiguousarray(values[:, [at[c] for c in cols]])
    else:
        rows, nums = split_rows(lines, h + 1, sep, len(names), where, allow_extra_empty=True)

        def numbers(cols: tuple[str, ...]) -> np.ndarray:
            return parse_numbers([[r[col[c]] for c in cols] for r in rows], nums, cols, where)
    if not len(nums):
        raise InputError(f"{where}: line {h + 1}: column header but no data rows")

    def group(key: str) -> np.ndarray | None:
        cols = _GROUPS[key]
        have = [c in col for c in cols]
        if not any(have):
            return None
        if not all(have):
            missing = [c for c, ok in zip(cols, have) if not ok]
            raise InputError(f"{where}: line {h + 1}: has {cols[have.index(True)]} but not {missing}")
        return numbers(cols)

    if (q := group("quat")) is not None:
        q = checked_quaternions(q, nums, f"{where}: Quat_q0..Quat_q3")
    elif (m := group("mat")) is not None:
        R = m.reshape(-1, 3, 3).transpose(0, 2, 1)  # rows of m list columns of R
        err = np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3)).max(axis=(1, 2))
        bad = np.isfinite(err) & ((err > ORTHONORMAL_TOLERANCE) | (np.linalg.det(R) < 0))
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(
                f"{where}: line {nums[i]}: Mat[1][1]..Mat[3][3] is not a rotation matrix "
                f"(|RᵀR − I| = {err[i]:.3g}, det = {np.linalg.det(R[i]):.3g}); expected an orthonormal matrix with det +1"
            )
        gap = ~np.isfinite(err)
        q = from_matrix(np.where(gap[:, None, None], np.eye(3), R))
        q[gap] = np.nan
    elif (e := group("euler")) is not None:
        q = from_euler("ZYX", np.radians(e[:, ::-1]))
    else:
        raise InputError(
            f"{where}: line {h + 1}: no orientation columns; expected Quat_q0..Quat_q3, Mat[1][1]..Mat[3][3] "
            f"or Roll, Pitch, Yaw, got {names}"
        )

    extra: dict[str, np.ndarray] = {}
    counter = stamp = None
    for name, key in (("PacketCounter", "packet_counter"), ("SampleTimeFine", "sample_time_fine")):
        if name not in col:
            continue
        v = numbers((name,))[:, 0]
        if np.isnan(v).all():
            continue  # exported but empty (e.g. SampleTimeFine without a clock)
        if np.isnan(v).any() or np.any(v != np.round(v)) or np.any(v < 0):
            i = int(np.argmax(np.isnan(v) | (v != np.round(v)) | (v < 0)))
            raise InputError(f"{where}: line {nums[i]}: {name}: expected a non-negative integer, got {cell(lines, int(nums[i]), sep, col[name])!r}")
        extra[key] = v
        if name == "PacketCounter":
            counter = unwrap(v.astype(np.int64), 1 << 16)
        else:
            stamp = unwrap(v.astype(np.int64), 1 << 32) * 1e-4

    rate = header_rate_hz(info, "Update Rate", where)
    if rate is None and stamp is None:
        raise InputError(f"{where}: no '// Update Rate: <rate>Hz' header line and no SampleTimeFine; cannot tell the sample rate")
    s = stem(path)
    dev = _DEVICE.search(s)
    meta = {
        "device_id": dev.group(1).upper() if dev else None,
        "filter_profile": info.get("Filter Profile"),
        "firmware_version": info.get("Firmware Version"),
        "start_time": info.get("Start Time"),
    }
    return Stream(
        sensor_id=dev.group(1).upper() if dev else s,
        file=where,
        quat=q,
        lines=np.asarray(nums, dtype=np.int64),
        acc=group("acc"),
        gyr=group("gyr"),
        mag=group("mag"),
        counter=counter,
        counter_shared=True,  # the Awinda station stamps one counter for the whole take
        stamp_s=stamp,
        stamp_wrap_s=(1 << 32) * 1e-4,
        rate_hz=rate,
        extra=extra,
        meta=meta,
    )


def read_xsens_mt(path: str | Path) -> Recording:
    """Read one Xsens MT Manager text export (one sensor).

    Parameters
    ----------
    path : str or Path
        ``.txt`` or gzipped ``.txt.gz``.

    Returns
    -------
    Recording
        One sensor, id = the 8-hex-digit device id ending the file name
        (``MT_012005D6_009-001_00B421E6.txt`` -> ``00B421E6``), else the file stem.
        Orientation from ``Quat_q*``, else ``Mat[i][j]``, else ``Roll/Pitch/Yaw``.
        ``source`` holds ``format``, ``files``, ``ecs = "ENU"`` (the MT Manager
        default), ``mag_unit``, the original ``packet_counter`` per sample and the
        header fields.

    Raises
    ------
    InputError
        On a missing header or column, a malformed or non-numeric cell, a non-unit
        quaternion or a non-rotation matrix; the message names file and line.

    See Also
    --------
    ergocap.io.read_trial : a folder of MT files of one take, aligned by packet counter.
    """
    return align([read_stream(path)], FORMAT, ecs="ENU", source={"mag_unit": "a.u."})
