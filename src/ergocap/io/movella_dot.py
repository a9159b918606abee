"""Movella (Xsens) DOT CSV exports, one file per sensor.

Two layouts occur: the bare one (``sep=,`` then the column header, rows end with a
comma) and the one with a header block (``DeviceTag:,…``, ``OutputRate:,60Hz``, …, a
blank line, then the column header). Columns read when present:

=====================  =====================================================  ==========
column                 meaning                                                stored as
=====================  =====================================================  ==========
PacketCounter          per-file sample counter (restarts at 0 or 1 per file)  ``source["packet_counter"]``
SampleTimeFine         device clock, µs, uint32 (wraps), common after sync    ``source["sample_time_fine"]``
Quat_W..Quat_Z         ``q_ECS_TRF``, ECS = ENU                                ``quat``
Euler_X..Euler_Z       roll, pitch, yaw in degrees, R = Rz(yaw) Ry(pitch) Rx(roll)  ``quat`` (if no Quat_*)
Acc_X..Acc_Z           specific force in TRF, m/s²                            ``acc``
Gyr_X..Gyr_Z           angular velocity in TRF, **deg/s**                     ``gyr`` (rad/s)
Mag_X..Mag_Z           magnetic field in TRF, a.u. (1 = field at calibration)  ``mag``
FreeAcc_X..FreeAcc_Z   acceleration without gravity, in ECS, m/s²             ``source["free_acc_ecs"]``
=====================  =====================================================  ==========

Evidence for the gyroscope unit (``tests/io/test_movella_dot.py``): on the upper-limb
trials the angular velocity differentiated from ``Quat_*`` equals ``Gyr_*`` times
π/180 (least-squares scale 0.01745 ± 0.00002, correlation 0.999 on the moving
sensors) — the columns are deg/s, in the sensor frame, and the quaternion is
``q_ECS_TRF``. At rest ``rotate(q, acc)`` is ``[0, 0, +9.8]``: the ECS is z-up (ENU).

The first row of the bare layout has acc and gyr exactly zero (the sensor has no
increment yet before its first packet): such all-zero rows are gaps, not readings.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..rotations import from_euler
from ._streams import Stream, align, counter_modulus, header_rate_hz, unwrap
from ._text import checked_quaternions, parse_numbers, read_lines, split_rows, stem
from .recording import InputError, Recording

__all__ = ["read_movella_dot", "looks_like_movella_dot"]

FORMAT = "movella_dot"
_MAC = re.compile(r"(?:^|_)([0-9A-Fa-f]{12})(?:_|$)")
_GROUPS = {
    "quat": ("Quat_W", "Quat_X", "Quat_Y", "Quat_Z"),
    "euler": ("Euler_X", "Euler_Y", "Euler_Z"),
    "acc": ("Acc_X", "Acc_Y", "Acc_Z"),
    "gyr": ("Gyr_X", "Gyr_Y", "Gyr_Z"),
    "mag": ("Mag_X", "Mag_Y", "Mag_Z"),
    "free_acc": ("FreeAcc_X", "FreeAcc_Y", "FreeAcc_Z"),
}
_HEADER_KEYS = {
    "DeviceTag": "device_tag",
    "FirmwareVersion": "firmware_version",
    "AppVersion": "app_version",
    "SyncStatus": "sync_status",
    "OutputRate": "output_rate",
    "FilterProfile": "filter_profile",
    "Measurement Mode": "measurement_mode",
    "StartTime": "start_time",
}


def looks_like_movella_dot(head: str) -> bool:
    """True if the start of a text file looks like a DOT CSV export."""
    first = head.lstrip("\ufeff").splitlines()[:40]
    if first and first[0].strip().lower().startswith("sep="):
        return True
    return any(("PacketCounter" in ln or "SampleTimeFine" in ln) and "," in ln and "\t" not in ln for ln in first)


def _find_header(lines: list[str], where: str) -> tuple[int, str, dict[str, str]]:
    """Index of the column header line, the separator and the ``Key:,value`` block."""
    sep = ","
    info: dict[str, str] = {}
    for i, ln in enumerate(lines[:60]):
        s = ln.strip().lstrip("\ufeff")
        if s.lower().startswith("sep="):
            sep = s[4:5] or ","
            continue
        names = [c.strip() for c in s.split(sep)]
        if "PacketCounter" in names or "SampleTimeFine" in names:
            return i, sep, info
        if ":" in names[0]:
            key = names[0].split(":")[0].strip()
            info[key] = sep.join(names[1:]).strip()
    raise InputError(
        f"{where}: no column header line found; expected a line like "
        "'PacketCounter,SampleTimeFine,Quat_W,Quat_X,Quat_Y,Quat_Z,...'"
    )


def read_stream(path: str | Path) -> Stream:
    """Parse one DOT CSV file into a :class:`~ergocap.io._streams.Stream` (no alignment)."""
    where = str(path)
    lines = read_lines(path)
    h, sep, info = _find_header(lines, where)
    names = [c.strip() for c in lines[h].strip().lstrip("\ufeff").split(sep)]
    while names and not names[-1]:
        names.pop()  # the bare layout ends the header with a separator
    col = {n: j for j, n in enumerate(names)}
    rows, nums = split_rows(lines, h + 1, sep, len(names), where, allow_extra_empty=True)
    if not rows:
        raise InputError(f"{where}: line {h + 1}: column header but no data rows")

    def group(key: str) -> np.ndarray | None:
        cols = _GROUPS[key]
        have = [c in col for c in cols]
        if not any(have):
            return None
        if not all(have):
            missing = [c for c, ok in zip(cols, have) if not ok]
            raise InputError(f"{where}: line {h + 1}: has {cols[have.index(True)]} but not {missing}")
        return parse_numbers([[r[col[c]] for c in cols] for r in rows], nums, cols, where)

    q = group("quat")
    if q is None:
        eul = group("euler")
        if eul is None:
            raise InputError(
                f"{where}: line {h + 1}: no orientation columns; expected Quat_W,Quat_X,Quat_Y,Quat_Z "
                f"or Euler_X,Euler_Y,Euler_Z, got {names}"
            )
        q = from_euler("ZYX", np.radians(eul[:, ::-1]))
    else:
        q = checked_quaternions(q, nums, f"{where}: Quat_W..Quat_Z")
    acc, gyr, mag = group("acc"), group("gyr"), group("mag")
    if gyr is not None:
        gyr = np.radians(gyr)
    if acc is not None and gyr is not None:
        dead = np.all(acc == 0, axis=1) & np.all(gyr == 0, axis=1)
        acc[dead] = np.nan
        gyr[dead] = np.nan

    extra: dict[str, np.ndarray] = {}
    counter = stamp = None
    for name, key in (("PacketCounter", "packet_counter"), ("SampleTimeFine", "sample_time_fine")):
        if name in col:
            v = parse_numbers([[r[col[name]]] for r in rows], nums, [name], where)[:, 0]
            if np.isnan(v).any() or np.any(v != np.round(v)) or np.any(v < 0):
                i = int(np.argmax(np.isnan(v) | (v != np.round(v)) | (v < 0)))
                raise InputError(f"{where}: line {nums[i]}: {name}: expected a non-negative integer, got {rows[i][col[name]]!r}")
            extra[key] = v
            iv = v.astype(np.int64)
            if name == "PacketCounter":
                counter = unwrap(iv, counter_modulus(iv))
            else:
                stamp = unwrap(iv, 1 << 32) * 1e-6
    if counter is None and stamp is None:
        raise InputError(f"{where}: line {h + 1}: expected a PacketCounter or SampleTimeFine column, got {names}")
    free = group("free_acc")
    if free is not None:
        extra["free_acc_ecs"] = free

    rate = header_rate_hz(info, "OutputRate", where)
    s = stem(path)
    mac = _MAC.search(s)
    meta = {v: info[k] for k, v in _HEADER_KEYS.items() if k in info}
    meta.setdefault("device_tag", s.split("_")[0])
    meta["device_address"] = mac.group(1).upper() if mac else None
    used = {c for g in _GROUPS.values() for c in g} | {"PacketCounter", "SampleTimeFine"}
    meta["ignored_columns"] = [n for n in names if n not in used]
    return Stream(
        sensor_id=mac.group(1).upper() if mac else s.split("_")[0],
        file=where,
        quat=q,
        lines=np.asarray(nums, dtype=np.int64),
        acc=acc,
        gyr=gyr,
        mag=mag,
        counter=counter,
        counter_shared=False,  # each DOT file's counter restarts; SampleTimeFine is the shared clock
        stamp_s=stamp,
        stamp_wrap_s=(1 << 32) * 1e-6,
        rate_hz=rate,
        extra=extra,
        meta=meta,
    )


def read_movella_dot(path: str | Path) -> Recording:
    """Read one Movella DOT CSV export (one sensor).

    Parameters
    ----------
    path : str or Path
        ``.csv`` or gzipped ``.csv.gz``.

    Returns
    -------
    Recording
        One sensor. The id is the device's Bluetooth address when the file name carries
        it (``1TRK_80710194DFC4_20230110_154846.csv`` -> ``80710194DFC4``), else the file
        name up to the first ``_`` (``LFemur_20210820_….csv`` -> ``LFemur``). Lost packets
        (jumps of the packet counter) are NaN gaps. ``source`` holds ``format``,
        ``files``, ``ecs = "ENU"``, ``mag_unit``, the original ``packet_counter`` and
        ``sample_time_fine`` (µs) per sample, and the header fields.

    Raises
    ------
    InputError
        On a missing header or column, a malformed or non-numeric cell, a non-unit
        quaternion or a counter that goes backwards; the message names file and line.

    See Also
    --------
    ergocap.io.read_trial : a folder of DOT files of one take, aligned.
    """
    return align([read_stream(path)], FORMAT, ecs="ENU", source={"mag_unit": "a.u."})
